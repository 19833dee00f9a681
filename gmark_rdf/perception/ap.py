"""Detection average precision as V2V4Real scores it (OpenCOOD ``eval_utils``), in numpy.

Contents: constants of the official evaluation; :func:`compute_bev_iou` (oriented boxes, exact
convex-polygon intersection); :func:`compute_rotated_nms`; :func:`compute_frame_matches` (one
frame's TP/FP list); :func:`compute_average_precision` (VOC all-point AP over the accumulated
lists). The orchestrator that applies a detection profile to real frames is
``gmark_rdf.perception.evaluate``.

The rules, each as V2V4Real's published code (``ucla-mobility/V2V4Real``: ``opencood/utils/
eval_utils.py``, ``box_utils.py``, ``common_utils.py``, ``data_utils/post_processor/``,
``hypes_yaml/point_pillar_late_fusion.yaml``) has it:

* **IoU** is the area IoU of the boxes' bird's-eye-view footprints, oriented (OpenCOOD builds a
  shapely polygon from the first four corners and divides intersection by union area). So BEV
  IoU is not a stand-in here: it is what the published AP@0.5 / AP@0.7 measure. We intersect
  the two convex quadrilaterals exactly (vertices of each inside the other plus edge crossings,
  ordered by angle, shoelace area) instead of calling shapely.
* **Matching** per frame: detections in descending score; each takes the remaining ground-truth
  box of highest IoU if that IoU >= the threshold (a TP, the box is removed), else it is a FP.
  Ties in score keep input order (stable sort; OpenCOOD's ``np.argsort`` leaves them
  unspecified); ties in IoU take the first remaining box, as ``np.argmax`` does.
* **AP**: the TP/FP lists of all frames are concatenated *in frame order* and cumulated without
  re-sorting by score across frames — V2V4Real's ``calculate_ap`` (OpenCOOD added a
  ``global_sort_detections`` switch later, off by default). ``sort="global"`` re-sorts by score
  first (the textbook AP over confidence, stable for ties). Precision is made monotone from the
  right and integrated over every recall step (VOC2010 all-point interpolation, with the
  sentinels recall 0 -> precision 0 and recall 1 -> precision 0). No detections at all: AP 0.
* **Post-processing** of a detector's boxes (``VoxelPostprocessor.post_process``): scores >
  ``SCORE_THRESHOLD`` (0.2), rotated NMS at IoU > ``NMS_IOU`` (0.15) over all CAVs' boxes
  together (so late fusion = each CAV's boxes mapped into the ego frame, then one NMS), then
  boxes whose four corners are not all inside ``GT_RANGE_M`` are dropped.
* **Ground truth**: the union of both CAVs' boxes in the ego frame, de-duplicated by id, whose
  four corners lie inside ``GT_RANGE_M`` (x in [-100, 100], y in [-40, 40] m) — the same set
  for ego-only ("no fusion") and late fusion, so ego-only cannot reach objects only CAV_1
  annotated.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np

from gmark_rdf.kg.geometry import compute_box_corners
from gmark_rdf.scene.model import FloatArray

#: (x_min, x_max, y_min, y_max) of the evaluation, metres in the ego LiDAR frame (GT_RANGE).
GT_RANGE_M: tuple[float, float, float, float] = (-100.0, 100.0, -40.0, 40.0)
#: PointPillars post-processing: boxes scored above this are kept (``score_threshold``).
SCORE_THRESHOLD = 0.2
#: Rotated NMS drops a box whose BEV IoU with a kept, higher-scored box exceeds this.
NMS_IOU = 0.15
#: At most this many boxes enter NMS, highest scores first (OpenCOOD's ``top``).
NMS_TOP = 1000
#: IoU thresholds of the published table (AP@0.5, AP@0.7).
IOU_THRESHOLDS: tuple[float, ...] = (0.5, 0.7)

SortOrder = Literal["frame", "global"]
_EPS = 1e-9
_NEXT = np.array([1, 2, 3, 0])  # next corner of a quadrilateral


def compute_bev_corners(boxes: FloatArray) -> FloatArray:
    """(N, 4, 2) footprint corners of (N, >=7) boxes ``[x, y, z, l, w, h, yaw]``."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    return compute_box_corners(b[:, 0:2], b[:, 3], b[:, 4], b[:, 6])


def compute_polygon_area(corners: FloatArray) -> FloatArray:
    """(N,) areas of simple polygons (N, K, 2) by the shoelace formula."""
    k = corners.shape[1]
    nxt = corners[:, (np.arange(k) + 1) % k]
    cross = corners[..., 0] * nxt[..., 1] - corners[..., 1] * nxt[..., 0]
    area: FloatArray = 0.5 * np.abs(cross.sum(axis=1))
    return area


def _cross(o: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
    """z of (a - o) x (b - o), broadcast over leading axes."""
    return (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - (a[..., 1] - o[..., 1]) * (
        b[..., 0] - o[..., 0]
    )


def _inside(points: FloatArray, poly: FloatArray) -> np.ndarray:
    """(P, K) points (P, K, 2) inside or on convex counter-clockwise quads (P, 4, 2)."""
    a = poly[:, None, :, :]  # (P, 1, 4, 2)
    b = poly[:, _NEXT][:, None, :, :]
    c = _cross(a, b, points[:, :, None, :])  # (P, K, 4)
    return np.asarray((c >= -_EPS).all(axis=-1))


def compute_quad_intersection_area(a: FloatArray, b: FloatArray) -> FloatArray:
    """(P,) intersection areas of pairs of convex counter-clockwise quadrilaterals (P, 4, 2).

    The intersection of two convex polygons is the convex hull of the vertices of each inside
    the other and of their edge crossings; its centroid of vertices lies inside it, so sorting
    the points by angle around it orders the boundary, and the shoelace formula gives the area.
    Missing points are filled with the last valid one (zero-length edges add no area).
    """
    p = len(a)
    if p == 0:
        return np.zeros(0)
    a1, a2 = a, a[:, _NEXT]
    b1, b2 = b, b[:, _NEXT]
    # edge i of a against edge j of b: a1 + t (a2 - a1) = b1 + u (b2 - b1)
    da = (a2 - a1)[:, :, None, :]  # (P, 4, 1, 2)
    db = (b2 - b1)[:, None, :, :]  # (P, 1, 4, 2)
    diff = b1[:, None, :, :] - a1[:, :, None, :]  # (P, 4, 4, 2)
    den = da[..., 0] * db[..., 1] - da[..., 1] * db[..., 0]
    safe = np.where(np.abs(den) < _EPS, 1.0, den)
    t = (diff[..., 0] * db[..., 1] - diff[..., 1] * db[..., 0]) / safe
    u = (diff[..., 0] * da[..., 1] - diff[..., 1] * da[..., 0]) / safe
    crossing = (np.abs(den) >= _EPS) & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
    cross_pts = (a1[:, :, None, :] + t[..., None] * da).reshape(p, 16, 2)
    pts = np.concatenate([a, b, cross_pts], axis=1)  # (P, 24, 2)
    valid = np.concatenate([_inside(a, b), _inside(b, a), crossing.reshape(p, 16)], axis=1)
    n_valid = valid.sum(axis=1)
    weights = valid / np.maximum(n_valid, 1)[:, None]
    centre = (pts * weights[..., None]).sum(axis=1)  # (P, 2)
    angle = np.arctan2(pts[..., 1] - centre[:, None, 1], pts[..., 0] - centre[:, None, 0])
    order = np.argsort(np.where(valid, angle, np.inf), axis=1, kind="stable")
    ring = np.take_along_axis(pts, order[..., None], axis=1)
    last = np.take_along_axis(ring, np.maximum(n_valid - 1, 0)[:, None, None], axis=1)
    ring = np.where((np.arange(24)[None, :] < n_valid[:, None])[..., None], ring, last)
    out: FloatArray = np.where(n_valid >= 3, compute_polygon_area(ring), 0.0)
    return out


def compute_bev_iou(corners_a: FloatArray, corners_b: FloatArray) -> FloatArray:
    """(N, M) BEV IoU of oriented footprints (N, 4, 2) and (M, 4, 2) (counter-clockwise).

    Only pairs whose circumscribed circles meet are intersected; the others are 0.
    """
    n, m = len(corners_a), len(corners_b)
    iou = np.zeros((n, m))
    if n == 0 or m == 0:
        return iou
    ca, cb = corners_a.mean(axis=1), corners_b.mean(axis=1)
    ra = np.linalg.norm(corners_a - ca[:, None], axis=-1).max(axis=1)
    rb = np.linalg.norm(corners_b - cb[:, None], axis=-1).max(axis=1)
    gap = np.linalg.norm(ca[:, None] - cb[None, :], axis=-1)
    i, j = np.nonzero(gap < ra[:, None] + rb[None, :])
    if len(i) == 0:
        return iou
    inter = compute_quad_intersection_area(corners_a[i], corners_b[j])
    union = compute_polygon_area(corners_a)[i] + compute_polygon_area(corners_b)[j] - inter
    iou[i, j] = np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)
    return iou


def compute_rotated_nms(
    iou: FloatArray, scores: FloatArray, iou_max: float = NMS_IOU
) -> np.ndarray:
    """Indices kept by greedy NMS (highest score first, at most ``NMS_TOP``; a box is dropped
    when its IoU with a kept box exceeds ``iou_max``), given the boxes' (N, N) BEV IoU
    (:func:`compute_bev_iou` of the boxes with themselves)."""
    order = np.argsort(-np.asarray(scores, dtype=np.float64), kind="stable")[:NMS_TOP]
    alive = np.ones(len(order), dtype=bool)
    keep = []
    for k, i in enumerate(order):
        if alive[k]:
            keep.append(i)
            alive[k + 1 :] &= ~(iou[i, order[k + 1 :]] > iou_max)
    return np.asarray(keep, dtype=np.int64)


def compute_in_range(corners: FloatArray, range_m: Sequence[float] = GT_RANGE_M) -> np.ndarray:
    """(N,) all four corners inside ``range_m`` = (x_min, x_max, y_min, y_max)."""
    x0, x1, y0, y1 = range_m
    x, y = corners[..., 0], corners[..., 1]
    return np.asarray(((x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)).all(axis=-1))


def compute_frame_matches(iou: FloatArray, scores: FloatArray, threshold: float) -> FloatArray:
    """(D,) 1 for a TP, 0 for a FP, detections in descending score (stable).

    ``iou``: (D, G) detections x ground truth of one frame, detections in input order.
    """
    order = np.argsort(-np.asarray(scores, dtype=np.float64), kind="stable")
    tp = np.zeros(len(order))
    hits = iou[order] >= threshold
    if not hits.any():
        return tp
    remaining = np.ones(iou.shape[1], dtype=bool)
    for k in np.flatnonzero(hits.any(axis=1)):  # the others are FPs whatever remains
        cand = np.where(remaining, iou[order[k]], -1.0)
        g = int(np.argmax(cand))
        if cand[g] >= threshold:
            tp[k] = 1.0
            remaining[g] = False
    return tp


def compute_average_precision(
    tp: FloatArray, scores: FloatArray, n_gt: int, sort: SortOrder = "frame"
) -> float:
    """VOC all-point AP in [0, 1] of accumulated matches (``tp`` 1/0 in frame order, each
    frame's detections by descending score) against ``n_gt`` ground-truth boxes."""
    tp = np.asarray(tp, dtype=np.float64)
    if sort == "global":
        tp = tp[np.argsort(-np.asarray(scores, dtype=np.float64), kind="stable")]
    elif sort != "frame":
        raise ValueError(f"sort must be 'frame' or 'global', not {sort!r}")
    if n_gt <= 0:
        raise ValueError("AP needs at least one ground-truth box")
    if len(tp) == 0:
        return 0.0
    cum_tp = np.cumsum(tp)
    recall = np.concatenate([[0.0], cum_tp / n_gt, [1.0]])
    precision = np.concatenate([[0.0], cum_tp / np.arange(1, len(tp) + 1), [0.0]])
    precision = np.maximum.accumulate(precision[::-1])[::-1]
    step = np.flatnonzero(recall[1:] != recall[:-1]) + 1
    return float(np.sum((recall[step] - recall[step - 1]) * precision[step]))
