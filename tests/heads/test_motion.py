"""Motion heads (NQ5/NQ7) on hand-made object tables."""

from __future__ import annotations

import numpy as np
import pytest

from gmark_rdf.heads.motion import (
    MotionConfig,
    answer_nq5,
    answer_nq7,
    compute_future_xy,
    compute_plan_future,
    compute_row_future,
    compute_row_futures,
    compute_velocity,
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


@pytest.mark.parametrize("model", ["cv", "ctrv"])
def test_rows_predicted_together_get_each_their_own_future(model):
    """A batch of every kind of row — reported velocity, track only, standing still, no cue,
    another CAV's body — gives each row, bit for bit, the future of its own cues."""
    hist = np.array([[9.5, 2.0, 1.0], [9.7, 4.0, 1.5], [9.9, 6.0, 2.5]])  # a track turning
    other = cav("1", (30.0, -3.5), plan=[(30 + 4 * k, -3.5) for k in range(1, 7)])
    rows = [(10.0, 2.0, 5.0, -1.0), (8.0, 3.0, np.nan, np.nan), (20.0, 3.0, 0.4, 0.3),
            (40.0, 0.0, np.nan, np.nan), (30.5, -3.0, 9.0, 0.0), (5.0, 5.0, 0.0, np.nan)]
    history = [np.empty((0, 3)), hist, np.empty((0, 3)), np.empty((0, 3)), np.empty((0, 3)), hist]
    t = table(rows, others=(other,), history=history)
    cfg = MotionConfig(model=model)
    order = [5, 0, 4, 1, 3, 2]
    got = compute_row_futures(t, order, cfg)
    for fut, k in zip(got, order, strict=True):
        if k == 4:  # within cav_match_m of CAV_1: its plan
            want = compute_plan_future(other)
        else:
            v = compute_velocity(t.xy[k], t.velocity_mps[k], t.history[k], t.t_s)
            w = compute_yaw_rate(t.history[k], t.xy[k], t.t_s, cfg.min_turn_points)
            want = compute_future_xy(t.xy[k], v, w, cfg)
        assert fut.tobytes() == want.tobytes(), k
        assert compute_row_future(t, k, cfg).tobytes() == want.tobytes()
    assert compute_row_futures(t, [], cfg).shape == (0, 30, 2)
