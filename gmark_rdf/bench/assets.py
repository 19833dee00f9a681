"""The official V2V-GoT processed-asset layout (``npy/`` folder) <-> kit frames / scene JSON.

File naming read from the official code (eddyhkchiu/V2V-GoT,
``DMSTrack/V2V4Real/opencood/tools/infrence_utils.py`` ``save_prediction_gt_temp`` /
``save_visible_gt_ids`` and ``inference.py`` ``load_gt_boxes_3d`` / ``load_det_boxes_3d`` /
``get_notable_gts_future_trajectory``); ``g`` is the global frame index of the split, ``cav`` is
``ego`` or ``1``::

    {g:04d}_gt.npy                          (N, 8, 3) GT box corners, CAV_EGO LiDAR frame
    {g:04d}_gt_object_id.npy                (N,) object ids, same order
    {g:04d}_gt_object_id_visible_to_{cav}.npy     ids in CAV cav's own annotation list
    {g:04d}_gt_object_id_invisible_to_{cav}.npy   the other ids
    {cav}/{g:04d}_pred.npy                  (M, 8, 3) that CAV's detections (CAV_EGO frame)
    {cav}/{g:04d}_pred_score.npy            (M,) detection scores
    {cav}/{g:04d}_lidar_pose.npy            (4, 4) LiDAR -> world

Corners follow the OpenCOOD ``boxes_to_corners_3d`` template (bottom face first:
(+l,−w), (+l,+w), (−l,+w), (−l,−w), then the top face), V2V4Real axes (x forward, z up).
The npy files carry no scene boundaries (the official code takes them from the dataset's
``len_record``); gmark writes and reads them as ``len_record.json`` (cumulative frame counts per
scene, OpenCOOD's convention). Without that file the folder is read as one scene.

    load_v2vgot_assets(root) -> list[dict]           kit frame dicts (+ "detections")
    save_v2vgot_assets(frames, root)                  kit frame dicts (optional "detections")
    to_scene_dict(frame) -> dict                      SCENE_FORMAT.md v1 scene from a kit frame
    compute_corners_from_boxes / compute_boxes_from_corners
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from gmark_rdf.bench.geometry import compute_relative_pose
from gmark_rdf.bench.kit import JsonDict
from gmark_rdf.errors import InputError, Problem

CAVS: tuple[tuple[str, str], ...] = (("ego", "ego"), ("1", "cav1"))  # (asset name, kit name)
LEN_RECORD_FILE = "len_record.json"
_CORNER_TEMPLATE = (
    np.array(
        [
            [1, -1, -1],
            [1, 1, -1],
            [-1, 1, -1],
            [-1, -1, -1],
            [1, -1, 1],
            [1, 1, 1],
            [-1, 1, 1],
            [-1, -1, 1],
        ],
        dtype=np.float64,
    )
    / 2.0
)
_GT_RE = re.compile(r"^(\d{4,})_gt\.npy$")


def compute_corners_from_boxes(boxes: np.ndarray) -> np.ndarray:
    """(N, 8, 3) corners of (N, 7) boxes [x, y, z, l, w, h, yaw_rad] (z = box centre)."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    local = _CORNER_TEMPLATE[None] * b[:, None, 3:6]
    c, s = np.cos(b[:, 6])[:, None], np.sin(b[:, 6])[:, None]
    x = c * local[..., 0] - s * local[..., 1]
    y = s * local[..., 0] + c * local[..., 1]
    return np.stack([x, y, local[..., 2]], axis=2) + b[:, None, :3]


def compute_boxes_from_corners(corners: np.ndarray) -> np.ndarray:
    """(N, 7) [x, y, z, l, w, h, yaw_rad] from (N, 8, 3) corners in the template order."""
    c = np.asarray(corners, dtype=np.float64).reshape(-1, 8, 3)
    center = c.mean(axis=1)
    length_vec = (c[:, 0] - c[:, 3] + c[:, 1] - c[:, 2]) / 2
    width_vec = (c[:, 1] - c[:, 0] + c[:, 2] - c[:, 3]) / 2
    length = np.linalg.norm(length_vec[:, :2], axis=1)
    width = np.linalg.norm(width_vec[:, :2], axis=1)
    height = c[:, 4:, 2].mean(axis=1) - c[:, :4, 2].mean(axis=1)
    yaw = np.arctan2(length_vec[:, 1], length_vec[:, 0])
    return np.stack([center[:, 0], center[:, 1], center[:, 2], length, width, height, yaw], axis=1)


def _box_dicts(
    boxes: np.ndarray, ids: np.ndarray | None = None, scores: np.ndarray | None = None
) -> list[dict[str, float | int]]:
    keys = ("x", "y", "z", "l", "w", "h", "yaw_rad")
    out: list[dict[str, float | int]] = []
    for k, b in enumerate(boxes):
        d: dict[str, float | int] = {}
        if ids is not None:
            d["id"] = int(ids[k])
        d |= {key: float(v) for key, v in zip(keys, b, strict=True)}
        if scores is not None:
            d["score"] = float(scores[k])
        out.append(d)
    return out


def _load(path: Path) -> np.ndarray:
    try:
        arr: np.ndarray = np.load(path, allow_pickle=False)
        return arr
    except (OSError, ValueError) as exc:
        raise InputError(f"{path} is not a readable .npy array ({exc})") from exc


def _scenes(root: Path, n_frames: int) -> list[int]:
    """Cumulative frame counts per scene."""
    f = root / LEN_RECORD_FILE
    if not f.exists():
        return [n_frames]
    try:
        rec = json.loads(f.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise InputError(f"{f} is not JSON; write a list of cumulative frame counts") from exc
    ok = isinstance(rec, list) and all(isinstance(x, int) for x in rec) and rec == sorted(rec)
    if not ok:
        raise InputError(
            f"{f} must be increasing cumulative frame counts",
            [Problem(pointer="", found=repr(rec)[:60], expected="[147, 261, ...]")],
        )
    return [int(x) for x in rec]


def load_v2vgot_assets(root: str | Path) -> list[JsonDict]:
    """Kit frame dicts from an official ``npy`` folder; per-CAV detections go to the extra key
    ``detections: {ego: [...], cav1: [...]}`` (boxes with ``score``); missing per-CAV files give
    empty lists / null poses."""
    r = Path(root)
    if not r.is_dir():
        raise InputError(f"{r}: no such folder; pass the official npy folder")
    globals_ = sorted(int(m.group(1)) for p in r.iterdir() if (m := _GT_RE.match(p.name)))
    if not globals_:
        raise InputError(f"{r} holds no NNNN_gt.npy file; is it the official npy folder?")
    bounds = _scenes(r, max(globals_) + 1)
    frames: list[JsonDict] = []
    for g in globals_:
        scene = next((i for i, end in enumerate(bounds) if g < end), len(bounds) - 1)
        start = bounds[scene - 1] if scene > 0 else 0
        boxes = compute_boxes_from_corners(_load(r / f"{g:04d}_gt.npy"))
        ids = _load(r / f"{g:04d}_gt_object_id.npy").astype(np.int64).reshape(-1)
        if len(ids) != len(boxes):
            raise InputError(f"{g:04d}_gt_object_id.npy has {len(ids)} ids for {len(boxes)} boxes")
        visible: dict[str, list[int]] = {}
        poses: JsonDict = {}
        detections: JsonDict = {}
        for asset, kit in CAVS:
            vf = r / f"{g:04d}_gt_object_id_visible_to_{asset}.npy"
            visible[kit] = [int(i) for i in _load(vf).reshape(-1)] if vf.exists() else []
            pf = r / asset / f"{g:04d}_lidar_pose.npy"
            poses[f"{kit}_lidar_to_world"] = (
                [float(v) for v in _load(pf).astype(np.float64).reshape(16)]
                if pf.exists()
                else None
            )
            df, sf = r / asset / f"{g:04d}_pred.npy", r / asset / f"{g:04d}_pred_score.npy"
            if df.exists():
                det = compute_boxes_from_corners(_load(df))
                scores = _load(sf).reshape(-1) if sf.exists() else np.ones(len(det))
                detections[kit] = _box_dicts(det, scores=scores)
            else:
                detections[kit] = []
        has_poses = all(v is not None for v in poses.values())
        frames.append(
            {
                "scene_index": scene,
                "frame": g - start,
                "global_frame": g,
                "num_frames_in_scene": bounds[scene] - start,
                "objects": _box_dicts(boxes, ids=ids),
                "visible_to": visible,
                "poses": ({**poses, "source": "v2vgot_npy"} if has_poses else None),
                "detections": detections,
            }
        )
    return frames


def save_v2vgot_assets(frames: Iterable[JsonDict], root: str | Path) -> int:
    """Write kit frames (ordered by scene, frame) as an official ``npy`` folder; returns the
    number of frames. Global indices are renumbered 0.. in that order; ``len_record.json`` keeps
    the scene boundaries. Detections come from an optional ``detections`` key (else empty)."""
    r = Path(root)
    r.mkdir(parents=True, exist_ok=True)
    for asset, _ in CAVS:
        (r / asset).mkdir(exist_ok=True)
    ordered = sorted(frames, key=lambda d: (int(d["scene_index"]), int(d["frame"])))
    bounds: list[int] = []
    for g, f in enumerate(ordered):
        if g > 0 and int(ordered[g - 1]["scene_index"]) != int(f["scene_index"]):
            bounds.append(g)
        objs = f.get("objects") or []
        boxes = np.array(
            [[o[k] for k in ("x", "y", "z", "l", "w", "h", "yaw_rad")] for o in objs],
            dtype=np.float64,
        ).reshape(-1, 7)
        ids = np.array([o["id"] for o in objs], dtype=np.int64)
        np.save(r / f"{g:04d}_gt.npy", compute_corners_from_boxes(boxes).astype(np.float32))
        np.save(r / f"{g:04d}_gt_object_id.npy", ids)
        vis = f.get("visible_to") or {}
        poses = f.get("poses") or {}
        dets = f.get("detections") or {}
        for asset, kit in CAVS:
            v = [int(i) for i in vis.get(kit, [])]
            np.save(r / f"{g:04d}_gt_object_id_visible_to_{asset}.npy", np.array(v, dtype=np.int64))
            np.save(
                r / f"{g:04d}_gt_object_id_invisible_to_{asset}.npy",
                np.array([i for i in ids if int(i) not in set(v)], dtype=np.int64),
            )
            pose = poses.get(f"{kit}_lidar_to_world")
            if pose is not None:
                np.save(
                    r / asset / f"{g:04d}_lidar_pose.npy",
                    np.asarray(pose, dtype=np.float64).reshape(4, 4),
                )
            det = dets.get(kit, [])
            dboxes = np.array(
                [[d[k] for k in ("x", "y", "z", "l", "w", "h", "yaw_rad")] for d in det],
                dtype=np.float64,
            ).reshape(-1, 7)
            np.save(
                r / asset / f"{g:04d}_pred.npy",
                compute_corners_from_boxes(dboxes).astype(np.float32),
            )
            np.save(
                r / asset / f"{g:04d}_pred_score.npy",
                np.array([d.get("score", 1.0) for d in det], dtype=np.float32),
            )
    bounds.append(len(ordered))
    (r / LEN_RECORD_FILE).write_text(json.dumps(bounds), encoding="utf-8")
    return len(ordered)


def to_scene_dict(frame: JsonDict) -> JsonDict:
    """A SCENE_FORMAT.md v1 scene (coordinates "ego") from a kit frame dict: each CAV's detections
    (``detections`` key) are its observations; CAV_1's pose comes from the LiDAR poses."""
    scene, local = int(frame["scene_index"]), int(frame["frame"])
    dets = frame.get("detections") or {}
    poses = frame.get("poses")
    cav1_pose = {"x_m": 0.0, "y_m": 0.0, "yaw_rad": 0.0}
    if (
        isinstance(poses, dict)
        and poses.get("ego_lidar_to_world")
        and poses.get("cav1_lidar_to_world")
    ):
        rel = compute_relative_pose(
            np.asarray(poses["cav1_lidar_to_world"]), np.asarray(poses["ego_lidar_to_world"])
        )
        cav1_pose = {
            "x_m": float(rel[0, 3]),
            "y_m": float(rel[1, 3]),
            "yaw_rad": float(np.arctan2(rel[1, 0], rel[0, 0])),
        }

    def observations(kit: str) -> list[JsonDict]:
        return [
            {
                "obs_id": f"{kit}/{k}",
                "class": "car",
                "x_m": d["x"],
                "y_m": d["y"],
                "z_m": d["z"],
                "length_m": d["l"],
                "width_m": d["w"],
                "height_m": d["h"],
                "yaw_rad": d["yaw_rad"],
                "confidence": float(min(1.0, max(0.0, d.get("score", 1.0)))),
            }
            for k, d in enumerate(dets.get(kit, []))
        ]

    return {
        "version": 1,
        "scene_id": f"v2vgot-{scene:02d}-{local:04d}",
        "timestamp_s": round(local * 0.1, 6),
        "coordinates": "ego",
        "agents": [
            {
                "agent_id": "ego",
                "role": "ego",
                "pose": {"x_m": 0.0, "y_m": 0.0, "yaw_rad": 0.0},
                "observations": observations("ego"),
            },
            {
                "agent_id": "cav1",
                "role": "partner",
                "pose": cav1_pose,
                "observations": observations("cav1"),
            },
        ],
        "history": [],
    }
