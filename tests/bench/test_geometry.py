"""Hand-computed cases for gmark_rdf.bench.geometry (BENCHMARK.md §3-4)."""

from __future__ import annotations

import numpy as np
import pytest

from gmark_rdf.bench.geometry import compute_boxes_overlap, compute_relative_pose
from gmark_rdf.qa.classes import compute_action, compute_speed_steering
from gmark_rdf.qa.geometry import (
    compute_box_corners_bev,
    compute_notable_objects,
    compute_occluders,
)
from gmark_rdf.qa.rules import CORRECTED, OFFICIAL, get_rules


def _pose(x: float, y: float, yaw: float = 0.0) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0, x], [s, c, 0, y], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=np.float32)


def test_relative_pose_is_inv_b_times_a_in_float32() -> None:
    rel = compute_relative_pose(_pose(15.0, 2.0), _pose(10.0, 0.0, np.pi / 2))
    assert rel.dtype == np.float32
    # (5, 2) in world, seen from a frame rotated by +90°: x' = 2, y' = -5
    np.testing.assert_allclose(rel[:2, 3], [2.0, -5.0], atol=1e-5)


def _line(step: float, dy: float = 0.0) -> np.ndarray:
    k = np.arange(1, 31, dtype=float)
    return np.stack([step * k, dy * k], axis=1)


@pytest.mark.parametrize(
    ("step", "speed"),
    [(1.7, 0), (1.6, 1), (0.81, 1), (0.8, 2), (0.41, 2), (0.4, 3), (0.03, 3), (0.02, 4), (0.0, 4)],
)
def test_speed_thresholds_are_strict(step: float, speed: int) -> None:
    # m = 5·step per 0.5 s: 8 m exactly (step 1.6) is "moderate", not "fast"
    assert compute_speed_steering(np.zeros(2), _line(step)).speed_idx == speed


@pytest.mark.parametrize(
    ("angle_deg", "steer"),
    [
        (0.0, 2),
        (4.999, 2),
        (-4.999, 2),
        (5.001, 3),
        (-5.001, 1),
        (14.999, 3),
        (15.001, 4),
        (-14.999, 1),
        (-15.001, 0),
        (40.0, 4),
        (-40.0, 0),
    ],
)
def test_steering_thresholds(angle_deg: float, steer: int) -> None:
    a = np.deg2rad(angle_deg)
    ss = compute_speed_steering(np.zeros(2), _line(np.cos(a), np.sin(a)))
    assert ss.angle_deg == pytest.approx(angle_deg)
    assert ss.dist == pytest.approx(5.0)
    assert ss.steering_idx == steer


def test_slow_motion_is_straight_whatever_the_angle() -> None:
    ss = compute_speed_steering(np.zeros(2), _line(0.0, 0.09))  # 0.45 m per 0.5 s, 90°
    assert (ss.speed_idx, ss.steering_idx) == (3, 2)


def test_actions() -> None:
    start = np.array([10.0, 0.0])
    assert compute_action(start, np.tile(start, (30, 1))) == 3  # stop -> staying
    assert compute_action(start, start + _line(1.0)) == 0  # straight
    k = np.arange(1, 31, dtype=float)
    # the classifier runs on per-frame velocities: m = (v_30 - v_0) / 6 must reach 0.5 m
    gentle = start + np.stack([k, -0.02 * k**2], axis=1)  # Δv = 1.16 m/frame
    left = start + np.stack([10 * k, -0.5 * k**2], axis=1)  # y < 0 is left
    right = start + np.stack([10 * k, 0.5 * k**2], axis=1)
    assert compute_action(start, gentle) == 0
    assert compute_action(start, left) == 1
    assert compute_action(start, right) == 2


def test_notable_objects_order_dedupe_and_limits() -> None:
    te = np.stack([np.arange(1, 31, dtype=float), np.zeros(30)], axis=1)
    centers = np.array(
        [[12.0, 2.4], [20.0, -1.5], [25.6, 3.3], [-5.0, 0.0], [29.0, 9.0], [15.0, 0.5]]
    )
    ids = np.array([2, 3, 1, 5, 6, 7])
    got = compute_notable_objects(te, centers, ids, np.zeros(2), rules=OFFICIAL)
    # smallest distances: id 7 (0.5 at step 14), id 3 (1.5, step 19), id 2 (2.4, step 11);
    # id 1 (3.32) and id 6 (9.0) drop out (3 kept); id 5 is behind the asker
    assert [n.object_id for n in got] == [2, 7, 3]  # ordered by x² + y²
    assert [n.step for n in got] == [11, 14, 19]
    assert [n.distance_m for n in got] == pytest.approx([2.4, 0.5, 1.5])


def test_notable_radius_is_strict() -> None:
    te = np.tile([5.0, 0.0], (30, 1))
    centers = np.array([[15.0, 0.0], [14.9, 0.0]])
    got = compute_notable_objects(te, centers, np.array([1, 2]), np.zeros(2), rules=OFFICIAL)
    assert [n.object_id for n in got] == [2]  # d = 10.0 stops the scan


def test_asker_exclusion_quirk_only_in_official_rules() -> None:
    te = np.stack([25.0 + 0.5 * np.arange(1, 31), np.full(30, 3.0)], axis=1)
    asker = np.array([25.0, 3.0])
    # the asker's own body, a real car 3 m ahead, a real car 8 m ahead
    centers = np.array([[25.6, 3.3], [28.0, 3.0], [33.0, 3.0]])
    ids = np.array([1, 4, 8])
    official = compute_notable_objects(te, centers, ids, asker, rules=OFFICIAL)
    corrected = compute_notable_objects(te, centers, ids, asker, rules=CORRECTED)
    # official test sqrt((x - ax - ay)² + (y - ay)²): body 2.42 ≥ 2 kept; car at 28 m: 0 < 2 dropped
    assert [n.object_id for n in official] == [1, 8]
    assert [n.object_id for n in corrected] == [4, 8]
    # for CAV_EGO at the origin both tests agree
    at_origin = compute_notable_objects(
        te - asker, centers - asker, ids, np.zeros(2), rules=OFFICIAL
    )
    assert [n.object_id for n in at_origin] == [4, 8]


def test_behind_uses_ego_x_officially_and_asker_heading_when_corrected() -> None:
    heading = np.array([0.0, 1.0])  # asker drives along +y
    te = np.stack([np.zeros(30), np.arange(1, 31, dtype=float)], axis=1)
    centers = np.array([[-1.0, 8.0]])  # ahead along +y but x < ax
    off = compute_notable_objects(
        te, centers, np.array([1]), np.zeros(2), rules=OFFICIAL, asker_heading=heading
    )
    cor = compute_notable_objects(
        te, centers, np.array([1]), np.zeros(2), rules=CORRECTED, asker_heading=heading
    )
    assert off == [] and [n.object_id for n in cor] == [1]


def _corners(boxes: list[list[float]]) -> np.ndarray:
    return compute_box_corners_bev(np.array(boxes, dtype=float))


def test_occluders_nearest_first_and_shadowing() -> None:
    boxes = [[10, 0, 4, 2, 0], [20, 0, 4, 2, 0], [20, 10, 4, 2, 0], [2, 0, 4, 2, 0]]
    c = np.array(boxes, dtype=float)[:, :2]
    occ = compute_occluders(np.zeros(2), c, _corners(boxes), rules=OFFICIAL)
    # box 3 is < 3 m away (skipped); box 1 is behind box 0; box 2 is off to the side
    assert occ == [0, 2]


def test_occluders_at_most_three() -> None:
    boxes = [[10, 10 * k, 4, 2, 0] for k in range(-3, 4)]
    c = np.array(boxes, dtype=float)[:, :2]
    assert len(compute_occluders(np.zeros(2), c, _corners(boxes), rules=OFFICIAL)) == 3


def test_wrap_case_without_rotation_is_official_only() -> None:
    # occluder corners in quadrants 2, 3 and 4 around the viewpoint (its far side wraps ±π)
    occluder = [-3.0, -3.0, 2.0, 8.0, np.pi / 4]
    ahead = [20.0, 0.0, 4.0, 2.0, 0.0]
    boxes = [occluder, ahead]
    c = np.array(boxes)[:, :2]
    # official: rotation 0, the sector spans [-3.01, 3.04] rad and shadows the car ahead
    assert compute_occluders(np.zeros(2), c, _corners(boxes), rules=OFFICIAL) == [0]
    assert compute_occluders(np.zeros(2), c, _corners(boxes), rules=CORRECTED) == [0, 1]


def test_centre_angle_not_normalised_is_official_only() -> None:
    occluder = [-10.0, 0.0, 4.0, 2.0, 0.0]  # quadrants 2 and 3: rotated by π/2
    behind_q2 = [-30.0, 0.5, 4.0, 2.0, 0.0]  # behind it, centre angle in quadrant 2
    behind_q3 = [-30.0, -0.5, 4.0, 2.0, 0.0]
    boxes = [occluder, behind_q2, behind_q3]
    c = np.array(boxes)[:, :2]
    assert compute_occluders(np.zeros(2), c, _corners(boxes), rules=OFFICIAL) == [0, 1]
    assert compute_occluders(np.zeros(2), c, _corners(boxes), rules=CORRECTED) == [0]


def test_box_overlap() -> None:
    a = _corners([[0, 0, 4, 2, 0]])[0]
    assert compute_boxes_overlap(a, _corners([[3.9, 0, 4, 2, 0]])[0])
    assert not compute_boxes_overlap(a, _corners([[4.1, 0, 4, 2, 0]])[0])
    assert compute_boxes_overlap(a, _corners([[2.5, 2.0, 4, 2, np.pi / 4]])[0])
    assert not compute_boxes_overlap(a, _corners([[0, 3.5, 4, 2, np.pi / 2]])[0])


def test_get_rules() -> None:
    assert get_rules("official") is OFFICIAL and get_rules(CORRECTED) is CORRECTED
    with pytest.raises(ValueError):
        get_rules("strict")
