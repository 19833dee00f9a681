import math

import numpy as np
import pytest

from gmark_rdf.perception.ap import (
    compute_average_precision,
    compute_bev_corners,
    compute_bev_iou,
    compute_frame_matches,
    compute_in_range,
    compute_rotated_nms,
)


def _box(x, y, length, width, yaw=0.0):
    return [x, y, -1.0, length, width, 1.5, yaw]


def _iou(a, b):
    return compute_bev_iou(compute_bev_corners(np.array([a])), compute_bev_corners(np.array([b])))[
        0, 0
    ]


def test_iou_hand_computed_cases():
    assert _iou(_box(0, 0, 4, 2), _box(0, 0, 4, 2)) == pytest.approx(1.0)
    # shifted 1 m along the length: intersection 3 x 2 = 6, union 8 + 8 - 6 = 10
    assert _iou(_box(0, 0, 4, 2), _box(1, 0, 4, 2)) == pytest.approx(0.6)
    # a 2 m square and itself turned 45 degrees: a regular octagon of area 8 (sqrt 2 - 1)
    octagon = 8 * (math.sqrt(2) - 1)
    assert _iou(_box(0, 0, 2, 2), _box(0, 0, 2, 2, math.pi / 4)) == pytest.approx(
        octagon / (8 - octagon)
    )
    # a 4 x 2 box turned 90 degrees about its centre: a 2 x 2 overlap
    assert _iou(_box(5, 5, 4, 2), _box(5, 5, 4, 2, math.pi / 2)) == pytest.approx(4 / 12)
    assert _iou(_box(0, 0, 4, 2), _box(4, 0, 4, 2)) == pytest.approx(0.0)  # touching
    assert _iou(_box(0, 0, 4, 2), _box(30, 0, 4, 2)) == 0.0


def test_iou_is_symmetric_and_invariant_under_a_rigid_motion():
    rng = np.random.default_rng(4)
    n = 40
    boxes = np.column_stack(
        [
            rng.uniform(-4, 4, n),
            rng.uniform(-4, 4, n),
            np.zeros(n),
            rng.uniform(1, 6, n),
            rng.uniform(0.5, 3, n),
            np.ones(n),
            rng.uniform(-np.pi, np.pi, n),
        ]
    )
    c = compute_bev_corners(boxes)
    iou = compute_bev_iou(c, c)
    assert np.allclose(iou, iou.T) and np.allclose(np.diag(iou), 1.0)
    assert ((iou >= 0) & (iou <= 1 + 1e-12)).all() and (iou[~np.eye(n, dtype=bool)] > 0).any()
    moved = boxes.copy()
    th = 0.7
    moved[:, 0] = 50 + np.cos(th) * boxes[:, 0] - np.sin(th) * boxes[:, 1]
    moved[:, 1] = -20 + np.sin(th) * boxes[:, 0] + np.cos(th) * boxes[:, 1]
    moved[:, 6] += th
    cm = compute_bev_corners(moved)
    assert np.allclose(compute_bev_iou(cm, cm), iou, atol=1e-9)


def test_rotated_nms_keeps_the_best_of_each_overlapping_group():
    boxes = np.array([_box(0, 0, 4, 2), _box(0.5, 0, 4, 2), _box(20, 0, 4, 2), _box(3.9, 0, 4, 2)])
    c = compute_bev_corners(boxes)
    scores = np.array([0.8, 0.9, 0.7, 0.6])
    # box 1 wins; box 0 overlaps it (IoU 0.78) and goes; box 3 overlaps box 1 by IoU
    # 0.6 / 7.4 = 0.08 <= 0.15 and box 0 (already dropped) more: it stays, as does box 2
    assert compute_rotated_nms(compute_bev_iou(c, c), scores).tolist() == [1, 2, 3]
    assert compute_rotated_nms(np.zeros((0, 0)), np.zeros(0)).tolist() == []


def test_range_filter_needs_all_four_corners_inside():
    c = compute_bev_corners(np.array([_box(97.0, 0, 4, 2), _box(99.0, 0, 4, 2), _box(0, 39, 4, 2)]))
    assert compute_in_range(c).tolist() == [True, False, True]


def test_matching_is_greedy_by_score_and_one_to_one():
    # detection 0 (score 0.9) overlaps ground truth 0 with IoU 0.6, detection 1 (0.8) with 0.8
    iou = np.array([[0.6, 0.0], [0.8, 0.1]])
    scores = np.array([0.9, 0.8])
    assert compute_frame_matches(iou, scores, 0.5).tolist() == [1.0, 0.0]  # 0 takes it first
    assert compute_frame_matches(iou, scores, 0.7).tolist() == [0.0, 1.0]
    # descending score order, whatever the input order
    assert compute_frame_matches(iou[::-1], scores[::-1], 0.5).tolist() == [1.0, 0.0]
    assert compute_frame_matches(np.zeros((2, 0)), scores, 0.5).tolist() == [0.0, 0.0]


def test_average_precision_hand_computed():
    tp = np.array([1.0, 0.0, 1.0])
    scores = np.array([0.5, 0.9, 0.8])
    # frame order: recall .25 .25 .5, precision 1 .5 .667 -> envelope 1 .667 .667
    assert compute_average_precision(tp, scores, 4) == pytest.approx(0.25 + 0.25 * 2 / 3)
    # re-sorted by score: TP flags 0 1 1 -> precision 0 .5 .667 -> envelope .667 everywhere
    assert compute_average_precision(tp, scores, 4, "global") == pytest.approx(0.5 * 2 / 3)
    assert compute_average_precision(np.ones(5), np.ones(5), 5) == pytest.approx(1.0)
    assert compute_average_precision(np.zeros(0), np.zeros(0), 3) == 0.0
    with pytest.raises(ValueError, match="sort"):
        compute_average_precision(tp, scores, 4, "score")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="ground-truth"):
        compute_average_precision(tp, scores, 0)
