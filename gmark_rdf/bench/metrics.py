"""Pure numpy metrics of V2V-GoT-QA (BENCHMARK.md §5). No I/O, no text parsing.

    compute_greedy_matches(pred, gt)        one-to-one pairs, globally closest first
    compute_any_match_counts(pred, gt, tau) NQ4 any-match counts with d ≤ τ
    compute_prf(n_tp_pred, n_pred, n_tp_gt, n_gt)
    compute_existence(gt_exists, pred_exists)
    compute_l2_by_horizon(pred, gt)         mean L2 of the first 2 / 4 / 6 waypoints
    compute_first_collision(traj, start, boxes_per_waypoint)

Zero denominators give 0.0 (the official script would print nan), except that a split with no
predicted and no ground-truth objects scores 1.0; F1 with P + R = 0 is 0.0.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gmark_rdf.bench.constants import EGO_BOX_LENGTH_M, EGO_BOX_WIDTH_M, L2_HORIZONS
from gmark_rdf.bench.geometry import compute_boxes_overlap
from gmark_rdf.qa.geometry import compute_box_corners_bev

_AABB_MARGIN_M = 1e-6  # metres of slack on the bounding-rectangle pre-test of a collision


def _ratio(num: float, den: float) -> float:
    return float(num) / float(den) if den else 0.0


def compute_greedy_matches(pred: np.ndarray, gt: np.ndarray) -> list[tuple[int, int, float]]:
    """(pred index, gt index, distance) one-to-one pairs, globally closest first: the official
    ``greedy_match`` (distances sorted ground-truth-major with a stable sort, so ties go to the
    lowest GT index, then the lowest prediction index). (P, 2) and (G, 2) inputs."""
    p = np.asarray(pred, dtype=np.float64).reshape(-1, 2)
    g = np.asarray(gt, dtype=np.float64).reshape(-1, 2)
    if not len(p) or not len(g):
        return []
    d = np.linalg.norm(g[:, None, :] - p[None, :, :], axis=2)  # (G, P)
    gt_used = np.zeros(len(g), dtype=bool)
    pred_used = np.zeros(len(p), dtype=bool)
    pairs = []
    for flat in np.argsort(d.ravel(), kind="stable"):
        j, i = divmod(int(flat), len(p))
        if not gt_used[j] and not pred_used[i]:
            gt_used[j] = pred_used[i] = True
            pairs.append((i, j, float(d[j, i])))
    return pairs


def compute_any_match_counts(pred: np.ndarray, gt: np.ndarray, tau: float) -> tuple[int, int]:
    """(#predictions with some GT within d ≤ τ, #GT with some prediction within d ≤ τ)."""
    p = np.asarray(pred, dtype=np.float64).reshape(-1, 2)
    g = np.asarray(gt, dtype=np.float64).reshape(-1, 2)
    if not len(p) or not len(g):
        return 0, 0
    close = np.linalg.norm(p[:, None, :] - g[None, :, :], axis=2) <= tau
    return int(close.any(axis=1).sum()), int(close.any(axis=0).sum())


@dataclass(frozen=True, slots=True, kw_only=True)
class PRF:
    precision: float
    recall: float
    f1: float


def compute_prf(n_tp_pred: float, n_pred: float, n_tp_gt: float, n_gt: float) -> PRF:
    """Micro P/R/F1. Nothing predicted and nothing to find is perfect (1, 1, 1); otherwise a zero
    denominator gives 0."""
    if n_pred == 0 and n_gt == 0:
        return PRF(precision=1.0, recall=1.0, f1=1.0)
    p = _ratio(n_tp_pred, n_pred)
    r = _ratio(n_tp_gt, n_gt)
    f1 = 2 * p * r / (p + r) if p + r > 0 else 0.0
    return PRF(precision=p, recall=r, f1=f1)


@dataclass(frozen=True, slots=True, kw_only=True)
class Existence:
    precision: float
    recall: float
    f1: float
    accuracy: float


def compute_existence(gt_exists: np.ndarray, pred_exists: np.ndarray) -> Existence:
    g = np.asarray(gt_exists, dtype=bool)
    p = np.asarray(pred_exists, dtype=bool)
    tp = int(np.sum(g & p))
    fp = int(np.sum(~g & p))
    fn = int(np.sum(g & ~p))
    prf = compute_prf(tp, tp + fp, tp, tp + fn)
    return Existence(
        precision=prf.precision,
        recall=prf.recall,
        f1=prf.f1,
        accuracy=_ratio(int(np.sum(g == p)), len(g)),
    )


def compute_l2_by_horizon(pred: np.ndarray, gt: np.ndarray) -> dict[str, float]:
    """Mean over samples of the mean L2 error of the first 2 / 4 / 6 waypoints; (N, 6, 2) each."""
    p = np.asarray(pred, dtype=np.float64).reshape(-1, 6, 2)
    g = np.asarray(gt, dtype=np.float64).reshape(-1, 6, 2)
    err = np.linalg.norm(p - g, axis=2)
    return {h: float(err[:, :n].mean()) if len(err) else 0.0 for h, n in L2_HORIZONS}


def compute_first_collision(
    traj: np.ndarray,
    boxes_per_waypoint: Sequence[np.ndarray],
    ego_yaw_per_waypoint: Sequence[float] | None = None,
) -> int:
    """Index of the first waypoint whose 4 × 2 m asker box overlaps (positive area) a GT box of
    that waypoint's frame, or -1. As in the official ``check_has_collision`` the box is aligned
    with CAV_EGO's heading at that future frame (``ego_yaw_per_waypoint``, in CAV_EGO's frame at
    t; 0 when unknown). ``traj`` (6, 2); boxes (M, 5) [x, y, l, w, yaw] per waypoint, the asker's
    own body already left out."""
    pts = np.asarray(traj, np.float64).reshape(-1, 2)
    for i, boxes in enumerate(boxes_per_waypoint):
        yaw = float(ego_yaw_per_waypoint[i]) if ego_yaw_per_waypoint is not None else 0.0
        ego = compute_box_corners_bev(
            np.array([pts[i][0], pts[i][1], EGO_BOX_LENGTH_M, EGO_BOX_WIDTH_M, yaw])
        )[0]
        b = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
        if not len(b):
            continue
        corners = compute_box_corners_bev(b)
        # only boxes whose bounding rectangle comes within a hair of the asker box's can overlap
        # it (the separating-axis test decides; the margin keeps float ties for that test)
        lo, hi = corners.min(axis=1), corners.max(axis=1)
        e_lo, e_hi = ego.min(axis=0) - _AABB_MARGIN_M, ego.max(axis=0) + _AABB_MARGIN_M
        near = np.all((lo < e_hi) & (hi > e_lo), axis=1)
        if any(compute_boxes_overlap(ego, c) for c in corners[near]):
            return i
    return -1
