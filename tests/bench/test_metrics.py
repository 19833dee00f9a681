"""Hand-computed cases for gmark_rdf.bench.metrics."""

from __future__ import annotations

import numpy as np
import pytest

from gmark_rdf.bench import metrics as M


def test_greedy_takes_the_globally_closest_pair_first() -> None:
    pred = np.array([[0.0, 0.0], [1.0, 0.0]])
    gt = np.array([[0.9, 0.0], [3.0, 0.0]])
    pairs = M.compute_greedy_matches(pred, gt)
    # per-prediction nearest would pair both predictions with gt 0; greedy: (1, 0) first
    assert [(i, j) for i, j, _ in pairs] == [(1, 0), (0, 1)]
    assert [d for *_, d in pairs] == pytest.approx([0.1, 3.0])


def test_greedy_ties_go_to_the_lowest_gt_then_prediction_index() -> None:
    pred = np.array([[1.0, 0.0], [-1.0, 0.0]])
    gt = np.array([[0.0, 0.0], [0.0, 0.0]])
    assert [(i, j) for i, j, _ in M.compute_greedy_matches(pred, gt)] == [(0, 0), (1, 1)]


def test_greedy_one_to_one_with_duplicate_gt_and_empty_sides() -> None:
    pairs = M.compute_greedy_matches(np.array([[0.0, 0.0]]), np.array([[0.2, 0.0], [0.2, 0.0]]))
    assert len(pairs) == 1 and pairs[0][:2] == (0, 0)
    assert M.compute_greedy_matches(np.zeros((0, 2)), np.array([[1.0, 1.0]])) == []
    assert M.compute_greedy_matches(np.array([[1.0, 1.0]]), np.zeros((0, 2))) == []


def test_any_match_is_non_strict_and_not_one_to_one() -> None:
    pred = np.array([[0.5, 0.0]])
    gt = np.array([[0.0, 0.0], [0.0, 0.0], [9.0, 0.0]])
    assert M.compute_any_match_counts(pred, gt, 0.5) == (1, 2)  # d = 0.5 counts at τ = 0.5
    assert M.compute_any_match_counts(pred, gt, 0.4999) == (0, 0)
    assert M.compute_any_match_counts(np.zeros((0, 2)), gt, 4.0) == (0, 0)


def test_prf() -> None:
    prf = M.compute_prf(1, 2, 1, 4)
    assert (prf.precision, prf.recall) == (0.5, 0.25)
    assert prf.f1 == pytest.approx(2 * 0.5 * 0.25 / 0.75)
    assert M.compute_prf(0, 0, 0, 3) == M.PRF(precision=0.0, recall=0.0, f1=0.0)
    assert M.compute_prf(0, 0, 0, 0) == M.PRF(precision=1.0, recall=1.0, f1=1.0)


def test_existence() -> None:
    ex = M.compute_existence(np.array([1, 1, 0, 0]), np.array([1, 0, 1, 0]))
    assert (ex.precision, ex.recall, ex.f1, ex.accuracy) == (0.5, 0.5, 0.5, 0.5)


def test_l2_by_horizon() -> None:
    gt = np.zeros((1, 6, 2))
    pred = np.zeros((1, 6, 2))
    pred[0, :, 0] = [1, 1, 2, 2, 6, 6]
    got = M.compute_l2_by_horizon(pred, gt)
    assert got == {"1s": 1.0, "2s": 1.5, "3s": 3.0}


def test_first_collision() -> None:
    traj = np.stack([np.arange(1, 7) * 5.0, np.zeros(6)], axis=1)
    empty = [np.zeros((0, 5)) for _ in range(6)]
    assert M.compute_first_collision(traj, empty) == -1
    boxes = [np.zeros((0, 5)) for _ in range(6)]
    boxes[3] = np.array([[20.0, 2.0, 4.0, 2.0, 0.0]])  # touching sides (1 + 1 = 2): no area
    assert M.compute_first_collision(traj, boxes) == -1
    boxes[3] = np.array([[20.0, 1.9, 4.0, 2.0, 0.0]])  # 0.1 m overlap
    boxes[5] = np.array([[30.0, 0.0, 4.0, 2.0, 0.0]])
    assert M.compute_first_collision(traj, boxes) == 3
    # the asker box is aligned with CAV_EGO's future heading: turned by 90° it is 4 m wide
    boxes = [np.zeros((0, 5)) for _ in range(6)]
    boxes[0] = np.array([[5.0, 2.5, 4.0, 2.0, 0.0]])
    assert M.compute_first_collision(traj, boxes, [0.0] * 6) == -1
    assert M.compute_first_collision(traj, boxes, [np.pi / 2] * 6) == 0


def test_first_collision_pre_test_skips_only_boxes_that_cannot_overlap() -> None:
    """The bounding-rectangle pre-test gives the separating-axis test's answer on every waypoint:
    random boxes around random trajectories, many touching or just apart (rounded coordinates)."""
    from gmark_rdf.bench.geometry import compute_boxes_overlap
    from gmark_rdf.qa.geometry import compute_box_corners_bev

    def every_box(traj: np.ndarray, boxes: list[np.ndarray], yaws: list[float]) -> int:
        for i, b in enumerate(boxes):
            ego = compute_box_corners_bev(np.array([*traj[i], 4.0, 2.0, yaws[i]]))[0]
            if any(compute_boxes_overlap(ego, c) for c in compute_box_corners_bev(b)):
                return i
        return -1

    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(400):
        traj = np.round(rng.uniform(-6, 6, (6, 2)), 1)
        yaws = list(rng.choice([0.0, np.pi / 2, rng.uniform(-np.pi, np.pi)], 6))
        boxes = [
            np.column_stack([
                np.round(traj[i] + rng.uniform(-6, 6, (5, 2)), 1),
                rng.choice([4.0, 2.0, 1.0], (5, 1)),
                rng.choice([2.0, 1.0], (5, 1)),
                rng.choice([0.0, np.pi / 2, 0.3], (5, 1)),
            ])
            for i in range(6)
        ]
        want = every_box(traj, boxes, yaws)
        seen.add(want)
        assert M.compute_first_collision(traj, boxes, yaws) == want
    assert -1 in seen and len(seen) > 3
