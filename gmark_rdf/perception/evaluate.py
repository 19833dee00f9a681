"""AP of a detection profile on real ground-truth frames, ego-only and late-fused.

The profile is applied to each CAV's annotation list of every frame
(``gmark_rdf.scene.adapters.real_kit.compute_real_detections``), the boxes go through
V2V4Real's post-processing and are scored against the frame's union ground truth exactly as
``gmark_rdf.perception.ap`` describes. Two detection sets per frame:

* ``ego_only`` ("No Fusion" in V2V4Real): CAV_EGO's boxes alone.
* ``late_fusion``: CAV_EGO's boxes and CAV_1's boxes mapped into the ego frame with CAV_1's
  reported pose (carrying the profile's partner pose error), then one rotated NMS — OpenCOOD's
  late fusion. Messages are synchronous, as in the published "sync" table: the profile's
  ``partner_latency_frames`` does not apply (real frames have no motion to bring forward).

Frames are skipped, counted by reason, when they cannot be scored: no per-CAV visibility (train
scene 8) or no CAV_1 pose at all (no pose in the kit and nothing CAV_1 annotated to estimate it
from). On the train split CAV_1's pose is the adapter's estimate; a pose error there moves
nothing (boxes go out and back with the same pose) but the range the profile's fall-off and
noise see from CAV_1.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gmark_rdf.errors import InputError
from gmark_rdf.perception.ap import (
    GT_RANGE_M,
    IOU_THRESHOLDS,
    NMS_IOU,
    SCORE_THRESHOLD,
    SortOrder,
    compute_average_precision,
    compute_bev_corners,
    compute_bev_iou,
    compute_frame_matches,
    compute_in_range,
    compute_rotated_nms,
)
from gmark_rdf.perception.detection import DetectionProfile
from gmark_rdf.scene.adapters.kit_check import has_known_visibility
from gmark_rdf.scene.adapters.real_kit import compute_real_detections

MODES: tuple[str, ...] = ("ego_only", "late_fusion")
#: V2V4Real test split, PointPillars, sync (Xu et al., CVPR 2023), percent.
PUBLISHED_AP: dict[str, dict[str, float]] = {
    "ego_only": {"ap50": 39.8, "ap70": 22.0},
    "late_fusion": {"ap50": 55.0, "ap70": 26.7},
}


@dataclass(slots=True)
class _Accumulator:
    """TP flags and scores of one mode and threshold, in frame order."""

    tp: list[np.ndarray] = field(default_factory=list)
    scores: list[np.ndarray] = field(default_factory=list)


@dataclass(frozen=True, slots=True, kw_only=True)
class ApReport:
    """AP in percent per mode (``ap50``, ``ap70``), with what it was computed on."""

    ap: dict[str, dict[str, float]]
    frames: int
    gt_boxes: int
    detections: dict[str, int]
    skipped: dict[str, int]
    sort: SortOrder

    def to_dict(self) -> dict[str, Any]:
        return {
            **self.ap,
            "frames": self.frames,
            "gt_boxes": self.gt_boxes,
            "detections": self.detections,
            "skipped_frames": self.skipped,
            "evaluation": {
                "iou": "BEV footprint, oriented boxes",
                "gt_range_m": list(GT_RANGE_M),
                "score_threshold": SCORE_THRESHOLD,
                "nms_iou": NMS_IOU,
                "sort": self.sort,
            },
            "published": PUBLISHED_AP,
        }


_RECORD_FIELDS = ("scene_index", "frame", "objects", "visible_to")
_BOX_FIELDS = ("id", "x", "y", "z", "l", "w", "h", "yaw_rad")


def _check_record(record: Any, n: int) -> None:
    """InputError naming what is wrong with kit record ``n`` (1-based), if anything."""
    if not isinstance(record, dict):
        raise InputError(f"kit record {n} is not a JSON object (a kit holds one frame a line)")
    problem = next((f"no field {k!r}" for k in _RECORD_FIELDS if k not in record), None)
    objs = record.get("objects")
    if problem is None and not isinstance(objs, list):
        problem = "'objects' is not a list"
    if problem is None and not isinstance(record["visible_to"], dict):
        problem = "'visible_to' is not an object"
    for o in objs if problem is None and isinstance(objs, list) else []:
        bad = next(
            (k for k in _BOX_FIELDS if not isinstance(o, dict) or not _is_number(o.get(k))), None
        )
        if bad is not None:
            problem = f"an object has no number {bad!r}"
            break
    if problem is not None:
        raise InputError(
            f"kit record {n} is not a V2V4Real kit frame: {problem} "
            "(format: ../shared/data/v2v4real_gt/README.md)"
        )


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _frame_boxes(record: dict[str, Any]) -> np.ndarray:
    objs = record["objects"]
    boxes: np.ndarray = np.array(
        [[o["x"], o["y"], o["z"], o["l"], o["w"], o["h"], o["yaw_rad"]] for o in objs],
        dtype=np.float64,
    ).reshape(-1, 7)
    return boxes


def _post_process(iou: np.ndarray, corners: np.ndarray, scores: np.ndarray) -> np.ndarray:
    """Indices of the boxes kept by rotated NMS and the range filter (scores already above
    the threshold); ``iou`` (N, N) of the boxes with themselves."""
    kept = compute_rotated_nms(iou, scores)
    inside: np.ndarray = kept[compute_in_range(corners[kept])]
    return inside


def evaluate_profile_ap(
    records: Iterable[dict[str, Any]],
    *,
    profile: DetectionProfile,
    seed: int = 0,
    sort: SortOrder = "frame",
) -> ApReport:
    """AP@0.5 / AP@0.7 (percent) of ``profile`` on real kit frames, ego-only and late-fused."""
    acc = {(m, t): _Accumulator() for m in MODES for t in IOU_THRESHOLDS}
    n_det = dict.fromkeys(MODES, 0)
    skipped: dict[str, int] = {}
    frames = gt_total = 0
    for n, record in enumerate(records, 1):
        _check_record(record, n)
        if not has_known_visibility(record):
            skipped["no per-CAV visibility"] = skipped.get("no per-CAV visibility", 0) + 1
            continue
        try:
            cavs = compute_real_detections(record, profile=profile, seed=seed)
        except InputError:  # no CAV_1 pose and nothing to estimate it from
            skipped["no CAV_1 pose"] = skipped.get("no CAV_1 pose", 0) + 1
            continue
        gt = compute_bev_corners(_frame_boxes(record))
        gt = gt[compute_in_range(gt)]
        frames += 1
        gt_total += len(gt)
        # CAV_EGO's boxes first, then CAV_1's: ego-only is a leading block of the late set,
        # so one IoU matrix (boxes x [boxes, ground truth]) serves NMS and matching of both.
        scores = np.concatenate([c.confidence for c in cavs])
        keep = scores > SCORE_THRESHOLD
        corners = compute_bev_corners(np.concatenate([c.boxes for c in cavs]))[keep]
        scores = scores[keep]
        n_ego = int(keep[: len(cavs[0].confidence)].sum())
        iou = compute_bev_iou(corners, np.concatenate([corners, gt]))
        for mode, n in (("ego_only", n_ego), ("late_fusion", len(scores))):
            kept = _post_process(iou[:n, :n], corners[:n], scores[:n])
            n_det[mode] += len(kept)
            ranked = np.sort(scores[kept], kind="stable")[::-1]
            for t in IOU_THRESHOLDS:
                acc[mode, t].tp.append(
                    compute_frame_matches(iou[kept, len(scores) :], scores[kept], t)
                )
                acc[mode, t].scores.append(ranked)
    if gt_total == 0:
        raise InputError("no ground-truth box to score against in this kit (every frame skipped?)")
    ap = {
        mode: {
            f"ap{round(100 * t)}": round(
                100.0
                * compute_average_precision(
                    np.concatenate(acc[mode, t].tp),
                    np.concatenate(acc[mode, t].scores),
                    gt_total,
                    sort,
                ),
                2,
            )
            for t in IOU_THRESHOLDS
        }
        for mode in MODES
    }
    return ApReport(
        ap=ap, frames=frames, gt_boxes=gt_total, detections=n_det, skipped=skipped, sort=sort
    )
