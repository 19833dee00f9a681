"""NQ6 (notability), NQ8 (control) and NQ9 (gap-keeping trajectory) heads on hand-made cases."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gmark_rdf.heads.control import answer_nq8, compute_speed_steering_of_plan
from gmark_rdf.heads.notability import answer_nq6
from gmark_rdf.heads.trajectory import GapConfig, answer_nq9, compute_gap_plan
from tests.heads.tables import make_table

PLAN_20 = [(10.0 * k, 0.0) for k in range(1, 7)]  # 20 m/s straight along x


def table(rows, plan=PLAN_20, others=()):
    return make_table(rows, plan=plan, others=others)


def fmt(points):
    return "[" + ",".join(f"({x:.1f},{y:.1f})" for x, y in points) + "]"


@pytest.mark.parametrize(
    ("plan", "expected"),
    [
        (PLAN_20, (0, 2)),  # 10 m per 0.5 s: fast, straight
        ([(0.02 * k, 0.0) for k in range(1, 7)], (4, 2)),  # stop
        ([(1.5 * k, 0.0) for k in range(1, 7)], (3, 2)),  # very slow
        ([(2.5 * k, 2.5 * k) for k in range(1, 7)], (2, 4)),  # slow, right (y > 0)
    ],
)
def test_speed_steering_classes(plan, expected):
    assert compute_speed_steering_of_plan(np.zeros(2), np.asarray(plan), 0.0) == expected


def test_heading_matters_for_steering():
    plan = np.array([(3.0 * k, 3.0 * k) for k in range(1, 7)])
    # a vehicle already heading 45 degrees right drives this straight
    assert compute_speed_steering_of_plan(np.zeros(2), plan, np.pi / 4)[1] == 2


def test_gap_behind_slower_car_ahead():
    plan = np.asarray(PLAN_20)
    lead_now = np.array([[20.0, 0.0]])
    lead_future = (lead_now + np.arange(1, 7)[:, None] * np.array([2.5, 0.0]))[None]  # 5 m/s
    adjusted, changed = compute_gap_plan(np.zeros(2), plan, lead_now, lead_future, GapConfig())
    assert changed
    gap = lead_future[0, :, 0] - adjusted[:, 0]
    assert np.all(gap >= 6.0 - 1e-9)
    assert np.all(np.diff(adjusted[:, 0]) >= 0)  # never reverses
    assert adjusted[0, 0] == pytest.approx(10.0)  # the first waypoint still fits
    assert adjusted[-1, 0] == pytest.approx(35.0 - 6.0)


def test_no_change_for_car_in_next_lane_or_behind():
    plan = np.asarray(PLAN_20)
    now = np.array([[20.0, 3.6], [-10.0, 0.0]])
    fut = np.stack([now + k * np.array([2.5, 0.0]) for k in range(1, 7)], axis=1)
    adjusted, changed = compute_gap_plan(np.zeros(2), plan, now, fut, GapConfig())
    assert not changed
    assert adjusted == pytest.approx(plan)


def test_nq9_keeps_plan_or_slows_behind_slow_car():
    free = answer_nq9(table([(20.0, 3.6, 5.0, 0.0)]))
    assert free == f"The suggested future trajectory is {fmt(PLAN_20)}."
    blocked = answer_nq9(table([(20.0, 0.0, 5.0, 0.0)]))
    assert blocked != free
    assert "(29.0,0.0)." in blocked or "(29.0,0.0)]" in blocked


def test_nq9_reads_a_plan_shared_at_another_step_at_its_half_seconds():
    fine = [(2.0 * k, 0.0) for k in range(1, 31)]  # 20 m/s at 0.1 s steps
    t = dataclasses.replace(table([(20.0, 3.6, 5.0, 0.0)], plan=fine))
    t = dataclasses.replace(t, asker=dataclasses.replace(t.asker, plan_dt_s=0.1))
    assert answer_nq9(t) == f"The suggested future trajectory is {fmt(PLAN_20)}."
    short = dataclasses.replace(t, asker=dataclasses.replace(t.asker, plan_xy=np.array(
        [(5.0, 0.0), (10.0, 0.0)]), plan_dt_s=1.0))  # 1 s steps, 2 s long: the last one held
    assert answer_nq9(short) == ("The suggested future trajectory is "
                                 f"{fmt([(2.5, 0), (5, 0), (7.5, 0), (10, 0), (10, 0), (10, 0)])}.")


def test_nq8_fast_when_free_and_slower_behind_stopped_car():
    q = (
        "I am CAV_EGO at (0.0,0.0). What are the suggested speed and steering settings to avoid "
        "collision with nearby objects? Context: Where might those notable objects move in the "
        f"future if my planned future trajectory is {fmt(PLAN_20)}? "
    )
    free = answer_nq8(table([]), q + "There is no notable object. ")
    assert (
        free == "The suggested speed setting is: fast. The suggested steering setting is: straight."
    )
    stopped = q + (
        "There is a car at (25.0,0.0) staying at the same location. The predicted future "
        "trajectory is [(25.0,0.0)]. "
    )
    out = answer_nq8(table([]), stopped)
    assert "fast" not in out and "moderate" not in out
    assert "slow" in out or "stop" in out


def nq6_question(other_xy, other_plan):
    return (
        "I am CAV_EGO at (0.0,0.0). Where might other CAVs move in the future given their planned "
        f"future trajectories? Context: CAV_1 is at ({other_xy[0]:.1f},{other_xy[1]:.1f}). Its "
        f"planned future trajectory is {fmt(other_plan)}. Notable object context: "
        "There is no notable object. "
    )


def test_nq6_notable_cav_ahead_on_the_path():
    other_plan = [(30.0 + 10 * k, 0.0) for k in range(1, 7)]
    out = answer_nq6(table([]), nq6_question((30.0, 0.0), other_plan))
    assert out == (
        "CAV_1 is at (30.0,0.0) moving forward. Its planned future trajectory is [(90.0,0.0)]. "
        "CAV_1 is a notable object. Its planned future trajectory is its predicted future "
        "trajectory. "
    )


def test_nq6_not_notable_cav_behind_or_far_from_path():
    other_plan = [(-40.0 + 10 * k, 0.0) for k in range(1, 7)]
    behind = answer_nq6(table([]), nq6_question((-40.0, 0.0), other_plan))
    assert behind.endswith("CAV_1 is a not notable object. ")
    side = answer_nq6(table([]), nq6_question((30.0, 25.0), [(30.0, 25.0)] * 6))
    assert "staying at the same location" in side and "not notable" in side


def test_nq6_not_notable_when_three_closer_objects_crowd_it_out():
    rows = [(10.0, 0.0, 0, 0), (20.0, 0.0, 0, 0), (30.0, 0.5, 0, 0)]
    out = answer_nq6(table(rows), nq6_question((40.0, 4.0), [(40.0, 4.0)] * 6))
    assert "not notable" in out
    # with one of the three gone it is among the asker's three nearest to the path
    fewer = answer_nq6(table(rows[:2]), nq6_question((40.0, 4.0), [(40.0, 4.0)] * 6))
    assert "CAV_1 is a notable object" in fewer
