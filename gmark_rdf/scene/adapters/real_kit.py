"""Adapter for the real V2V4Real GT kit (``../shared/data/v2v4real_gt``, kit_version 1.0.0).

Reads frames at run time from a directory (default ``../shared/data/v2v4real_gt`` next to the
repository, overridable by ``GMARK_V2V4REAL_DIR``) and converts a frame into a scene JSON.

What a real train frame can and cannot give:

* Observations are the ground-truth boxes in each CAV's annotation list (``visible_to``), in
  the CAV_EGO LiDAR frame, class ``car`` (or the kit's ``class``). With the ``realistic``
  profile the detection model (drop-out, noise, confidence, clutter) is applied with range
  measured from the CAV and the visible fraction taken as 1 (the annotation list already says
  who sees what; no ray casting); the partner's boxes are mapped back into the ego frame with
  its pose plus the profile's partner pose error, as a receiver would
  (``compute_real_detections``); ``oracle`` keeps them exact. Messages are synchronous (real
  frames have no motion to bring a late message forward with).
* Train has **no poses**. The scene therefore uses ``coordinates: "ego"`` and the partner pose
  is an *estimate*: the centroid of the boxes CAV_1 annotated, leaving out boxes within 3 m of
  the ego origin (CAV_1's annotation of the ego itself), heading 0 (V2V4Real's CAVs mostly
  drive the same way). Its observations carry the flag ``partner_pose_estimated``. Where a kit
  has ``cav1_in_ego`` (poses known) that exact pose is used instead.
* Refused (InputError): ``coordinates: "agent"`` or ``history`` without poses (the ego motion
  between frames is unknown), and frames whose visibility is ``unavailable`` (scene 8).
* No velocities or planned trajectories are produced (no poses, no ego motion).
"""

from __future__ import annotations

import gzip
import json
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gmark_rdf.errors import InputError
from gmark_rdf.perception.detection import DetectionProfile, detect_objects, to_observations
from gmark_rdf.scene.adapters.kit_check import has_known_visibility
from gmark_rdf.scene.model import FloatArray

ENV_VAR = "GMARK_V2V4REAL_DIR"
EGO_SELF_RADIUS_M = 3.0
CAV_KEYS = ("ego", "cav1")


def default_real_dir() -> Path:
    """``$GMARK_V2V4REAL_DIR`` if set, else ``<repo>/../shared/data/v2v4real_gt``."""
    env = os.environ.get(ENV_VAR)
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[3].parent / "shared" / "data" / "v2v4real_gt"


def real_kit_file(directory: Path | None = None, split: str = "train") -> Path:
    """Path of the split's ``.jsonl.gz``; InputError saying how to point at it when absent."""
    base = Path(directory) if directory is not None else default_real_dir()
    path = base if base.suffix == ".gz" else base / f"{split}.jsonl.gz"
    if not path.is_file():
        raise InputError(f"V2V4Real GT kit not found at {path}; set {ENV_VAR} or pass --real-dir")
    return path


def iter_real_frames(
    directory: Path | None = None, split: str = "train"
) -> Iterator[dict[str, Any]]:
    """Frame records of the real kit, in file order (scene, then frame)."""
    with gzip.open(real_kit_file(directory, split), "rt", encoding="utf-8") as fh:
        for line in fh:
            if line.strip():
                yield json.loads(line)


def load_real_frame(
    scene_index: int, frame: int, directory: Path | None = None, split: str = "train"
) -> dict[str, Any]:
    """One frame record; InputError if the scene or frame does not exist."""
    for rec in iter_real_frames(directory, split):
        if rec["scene_index"] == scene_index and rec["frame"] == frame:
            return rec
    raise InputError(f"scene {scene_index} frame {frame} is not in the real {split} kit")


def estimate_partner_pose(record: dict[str, Any]) -> tuple[float, float, float, bool]:
    """(x, y, yaw, estimated) of CAV_1 in the ego frame; see the module docstring."""
    exact = record.get("cav1_in_ego")
    if exact:
        return float(exact["x"]), float(exact["y"]), float(exact["yaw_rad"]), False
    ids = set(record["visible_to"].get("cav1", []))
    pts = np.array(
        [
            [o["x"], o["y"]]
            for o in record["objects"]
            if o["id"] in ids and np.hypot(o["x"], o["y"]) > EGO_SELF_RADIUS_M
        ]
    ).reshape(-1, 2)
    if len(pts) == 0:
        raise InputError("cannot estimate CAV_1's pose: it annotated no object in this frame")
    centre = pts.mean(axis=0)
    return float(centre[0]), float(centre[1]), 0.0, True


def _r(v: float) -> float:
    x = round(float(v), 3)
    return 0.0 if x == 0 else x


@dataclass(frozen=True, slots=True, kw_only=True)
class RealCavDetections:
    """One CAV's detections of a real frame, in the CAV_EGO frame.

    ``pose``: (x, y, yaw) the CAV reports in the ego frame (the partner's carries the profile's
    pose error, and is an estimate when the kit has no pose); ``boxes`` (M, 7) were mapped into
    the ego frame with that reported pose, as a receiver would; ``gt_ids`` (M,) object id of
    each box, -1 for clutter.
    """

    agent_id: str
    pose: tuple[float, float, float]
    pose_estimated: bool
    boxes: FloatArray = field(repr=False)
    classes: tuple[str, ...]
    confidence: FloatArray = field(repr=False)
    track_ids: tuple[str, ...]
    gt_ids: np.ndarray = field(repr=False)


def compute_real_detections(
    record: dict[str, Any], *, profile: DetectionProfile, seed: int = 0
) -> tuple[RealCavDetections, ...]:
    """Apply ``profile`` to each CAV's annotation list of one real frame (see module docstring).

    Range is measured from each CAV; the partner's detections are mapped into the ego frame
    with its pose plus ``partner_pose_sigma_m`` / ``partner_yaw_sigma_rad`` Gaussian error.
    """
    if not has_known_visibility(record):
        raise InputError(
            f"scene {record['scene_index']} frame {record['frame']} has no per-CAV "
            "visibility (visibility_method 'unavailable', or no visible_to list for CAV_EGO "
            "and CAV_1); pick another frame"
        )
    px, py, pyaw, estimated = estimate_partner_pose(record)
    origins = {"ego": (0.0, 0.0, 0.0), "cav1": (px, py, pyaw)}
    objs = record["objects"]
    boxes = np.array(
        [[o["x"], o["y"], o["z"], o["l"], o["w"], o["h"], o["yaw_rad"]] for o in objs],
        dtype=np.float64,
    ).reshape(-1, 7)
    ids = np.array([o["id"] for o in objs], dtype=np.int64)
    classes = [str(o.get("class") or "car") for o in objs]
    out = []
    for k, key in enumerate(CAV_KEYS):
        ox, oy, oyaw = origins[key]
        c, s = np.cos(oyaw), np.sin(oyaw)
        local = boxes.copy()
        dx, dy = boxes[:, 0] - ox, boxes[:, 1] - oy
        local[:, 0], local[:, 1] = c * dx + s * dy, -s * dx + c * dy
        local[:, 6] = boxes[:, 6] - oyaw
        reachable = np.isin(ids, np.asarray(record["visible_to"].get(key, []), dtype=np.int64))
        rng = np.random.default_rng([seed, int(record["scene_index"]), int(record["frame"]), k])
        det = detect_objects(
            profile=profile,
            agent_id=key,
            boxes=local,
            classes=classes,
            ids=ids,
            velocities_mps=np.zeros((len(objs), 2)),
            reachable=reachable,
            visible_fraction=np.ones(len(objs)),
            range_m=100.0,
            rng=rng,
            seed=seed,
            frame=int(record["frame"]),
        )
        if k > 0 and (profile.partner_pose_sigma_m > 0 or profile.partner_yaw_sigma_rad > 0):
            noise = rng.normal(0.0, 1.0, 3)
            ox += profile.partner_pose_sigma_m * noise[0]
            oy += profile.partner_pose_sigma_m * noise[1]
            oyaw += profile.partner_yaw_sigma_rad * noise[2]
            c, s = np.cos(oyaw), np.sin(oyaw)
        ego_boxes = det.boxes.copy()  # back into the ego frame with the reported pose
        ego_boxes[:, 0] = ox + c * det.boxes[:, 0] - s * det.boxes[:, 1]
        ego_boxes[:, 1] = oy + s * det.boxes[:, 0] + c * det.boxes[:, 1]
        ego_boxes[:, 6] = det.boxes[:, 6] + oyaw
        out.append(
            RealCavDetections(
                agent_id=key,
                pose=(ox, oy, oyaw),
                pose_estimated=k > 0 and estimated,
                boxes=ego_boxes,
                classes=det.classes,
                confidence=det.confidence,
                track_ids=det.track_ids,
                gt_ids=np.append(ids, -1)[det.gt_index],  # clutter's index -1 picks the -1
            )
        )
    return tuple(out)


def real_frame_to_scene(
    record: dict[str, Any],
    *,
    profile: DetectionProfile,
    seed: int = 0,
    coordinates: str = "ego",
    history: int = 0,
) -> dict[str, Any]:
    """Scene JSON (version 1, coordinates "ego") of one real kit frame."""
    where = f"scene {record['scene_index']} frame {record['frame']}"
    if not has_known_visibility(record):
        raise InputError(
            f"{where} has no per-CAV visibility (visibility_method 'unavailable', or no "
            "visible_to list for CAV_EGO and CAV_1): its CAVs' detections cannot be made; "
            "pick another frame"
        )
    if not record.get("poses") and (coordinates != "ego" or history > 0):
        raise InputError(
            f"{where} has no CAV poses: only coordinates 'ego' without history can be "
            "produced from it (CAV_1's pose is estimated)"
        )
    if history > 0:
        raise InputError("history for real frames is not supported (ego motion unknown)")
    agents = []
    for k, det in enumerate(compute_real_detections(record, profile=profile, seed=seed)):
        flags = ["ground_truth_box"] + (["partner_pose_estimated"] if det.pose_estimated else [])
        obs = to_observations(
            det.agent_id,
            det.boxes,
            det.classes,
            det.confidence,
            det.track_ids,
            flags=[flags if g >= 0 else [*flags[1:], "clutter"] for g in det.gt_ids],
        )
        ox, oy, oyaw = det.pose
        agents.append(
            {
                "agent_id": det.agent_id,
                "role": "ego" if k == 0 else "partner",
                "pose": {"x_m": _r(ox), "y_m": _r(oy), "yaw_rad": _r(oyaw)},
                "observations": obs,
            }
        )
    return {
        "version": 1,
        "scene_id": f"{record['scene_name']}:{record['frame']}",
        "timestamp_s": _r(record["frame"] * 0.1),
        "coordinates": "ego",
        "agents": agents,
        "history": [],
    }
