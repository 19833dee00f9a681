"""Motion heads (NQ5/NQ7) on hand-made object tables."""

from __future__ import annotations

import numpy as np
import pytest

from gmark_rdf.heads.motion import (
    MotionConfig,
    answer_nq5,
    answer_nq7,
    compute_future_xy,
    compute_row_future,
    compute_yaw_rate,
)
from tests.heads.tables import cav, make_table


def table(rows, *, others=(), history=None):
    """rows: (x, y, vx, vy); the asker plans 5 m per 0.5 s along x."""
    return make_table(
        rows, plan=[(5 * k, 0) for k in range(1, 7)], others=others, history=history, t_s=10.0
    )


def test_constant_velocity_moves_object_3s_ahead():
    t = table([(10.0, 2.0, 5.0, -1.0)])
    fut = compute_row_future(t, 0, MotionConfig(model="cv"))
    assert fut.shape == (30, 2)
    assert fut[-1] == pytest.approx([25.0, -1.0])
    assert fut[9] == pytest.approx([15.0, 1.0])  # 1 s


def test_velocity_from_history_when_not_reported():
    hist = np.array([[9.6, 8.0, 0.0], [9.8, 9.0, 0.0]])  # 5 m/s along x
    t = table([(10.0, 0.0, np.nan, np.nan)], history=[hist])
    assert compute_row_future(t, 0, MotionConfig())[-1] == pytest.approx([25.0, 0.0], abs=1e-6)


def test_slow_noise_reads_as_standing_still():
    t = table([(20.0, 3.0, 0.4, 0.3)])
    out = answer_nq5(t, "I am CAV_EGO at (0.0,0.0). Q? Context: P? There is a car at (20.0,3.0). ")
    assert out == (
        "There is a car at (20.0,3.0) staying at the same location. "
        "The predicted future trajectory is [(20.0,3.0)]. "
    )


def test_constant_turn_rate_bends_the_path():
    cfg = MotionConfig(model="ctrv")
    # quarter circle history turning toward +y at 0.5 rad/s, speed 10 m/s
    ts = np.arange(-0.5, 0.0, 0.1)
    r = 20.0
    hist = np.stack([ts + 10.0, r * np.sin(0.5 * ts), r - r * np.cos(0.5 * ts)], axis=1)
    w = compute_yaw_rate(hist, np.zeros(2), 10.0, cfg.min_turn_points)
    assert w == pytest.approx(0.5, rel=0.1)
    fut = compute_future_xy(np.zeros(2), np.array([10.0, 0.0]), w, cfg)
    assert fut[-1, 1] > 15.0  # turned right (y > 0) by a lot over 3 s
    straight = compute_future_xy(np.zeros(2), np.array([10.0, 0.0]), w, MotionConfig(model="cv"))
    assert straight[-1] == pytest.approx([30.0, 0.0])


def test_nq5_uses_context_locations_and_other_cav_plan():
    other = cav("cav1", (-30.0, 0.0), [(-30 + 5 * k, 0) for k in range(1, 7)])
    t = table([(10.0, 0.0, 10.0, 0.0), (-29.5, 0.2, 8.0, 0.0)], others=[other])
    q = (
        "I am CAV_EGO at (0.0,0.0). Where? Context: Is there anything? "
        "There is a car at (-30.0,0.0). There is a car at (10.0,0.0). "
    )
    out = answer_nq5(t, q)
    assert out == (
        "There is a car at (-30.0,0.0) moving forward. The predicted future trajectory is "
        "[(0.0,0.0)]. There is a car at (10.0,0.0) moving forward. The predicted future "
        "trajectory is [(40.0,0.0)]. "
    )


def test_nq5_leaves_out_doubtful_rows_but_never_another_cav():
    other = cav("cav1", (-30.0, 0.0), [(-30 + 5 * k, 0) for k in range(1, 7)])
    t = table([(10.0, 0.0, 10.0, 0.0), (-29.5, 0.2, 8.0, 0.0), (20.0, 3.0, 0.0, 0.0)],
              others=[other])
    q = (
        "I am CAV_EGO at (0.0,0.0). Where? Context: Is there anything? "
        "There is a car at (-30.0,0.0). There is a car at (10.0,0.0). "
        "There is a car at (20.0,3.0). "
    )
    kept = answer_nq5(t, q, doubtful={1, 2})  # row 1 lies under cav1's location
    assert kept == answer_nq5(t, q.replace("There is a car at (20.0,3.0). ", ""))
    assert "(20.0,3.0)" not in kept and "(-30.0,0.0)" in kept and "(10.0,0.0)" in kept
    assert answer_nq5(t, q, doubtful={0, 1, 2}).count("There is a car") == 1  # the CAV


def test_nq7_takes_cav_plan_only_when_nq6_says_notable():
    t = table([(10.0, 0.0, 10.0, 0.0)])
    base = (
        "I am CAV_1 at (-5.0,0.0). Where? Context: There is a car at (10.0,0.0) moving forward. "
        "The predicted future trajectory is [(40.0,0.0)]. CAV_EGO is at (10.0,0.0) moving "
        "forward. Its planned future trajectory is [(70.0,0.0)]. "
    )
    notable = answer_nq7(t, base + "CAV_EGO is a notable object. Its planned future ...  ")
    assert "[(70.0,0.0)]" in notable and "(10.0,0.0)" in notable
    not_notable = answer_nq7(t, base + "CAV_EGO is a not notable object.  ")
    assert "[(40.0,0.0)]" in not_notable
