"""Simulated kits in the V2V4Real GT kit format (a frame per gzip JSON line); see KIT_FORMAT.md."""

from __future__ import annotations

import dataclasses
import gzip
import hashlib
import io
import json
from collections.abc import Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from gmark_rdf.errors import InputError
from gmark_rdf.scene.adapters.kit_check import checked_record
from gmark_rdf.sim.agents import CLASSES
from gmark_rdf.sim.config import KIT_VERSION, SimConfig
from gmark_rdf.sim.geometry import FloatArray, compute_relative_pose, pose_matrix, to_local_boxes
from gmark_rdf.sim.plan import ScenePlan, plan_scenes
from gmark_rdf.sim.sensor import compute_sensor_reading
from gmark_rdf.sim.world import FrameTruth, SceneTruth, simulate_scene

VISIBILITY_METHOD = "sim_raycast"


def cav_key(k: int) -> str:
    """Kit key of CAV ``k``: ``ego``, ``cav1``, ``cav2``, ..."""
    return "ego" if k == 0 else f"cav{k}"


def compute_cav_poses(
    frame: FrameTruth, cav_ids: tuple[int, ...], lidar_height_m: float
) -> list[FloatArray]:
    """4x4 LiDAR->world pose of each CAV (LiDAR at the box centre, ``lidar_height_m`` up)."""
    poses = []
    for cid in cav_ids:
        b = frame.boxes[int(np.flatnonzero(frame.ids == cid)[0])]
        poses.append(pose_matrix(b[0], b[1], b[6], lidar_height_m))
    return poses


def compute_frame_visibility(
    frame: FrameTruth, cav_ids: tuple[int, ...], poses: list[FloatArray], cfg: SimConfig
) -> tuple[np.ndarray, list[np.ndarray]]:
    """(annotated (N,), visible per CAV [(N,)...]): ray-cast annotation and perception masks."""
    sensor = cfg.sensor
    annotated = np.zeros(len(frame.ids), dtype=bool)
    visible = []
    for k, (cid, pose) in enumerate(zip(cav_ids, poses, strict=True)):
        own = int(np.flatnonzero(frame.ids == cid)[0])
        range_m = sensor.range_for(k)
        reading = compute_sensor_reading(
            pose,
            frame.boxes,
            range_m=range_m + sensor.annotation_margin_m,
            n_rays=sensor.n_rays,
            own_box=own,
            height_aware=sensor.height_aware,
            min_visible_height_m=sensor.min_visible_height_m,
        )
        annotated |= (reading.hits >= sensor.annotation_min_hits) & (
            reading.range_m <= range_m + sensor.annotation_margin_m
        )
        visible.append((reading.hits >= sensor.min_hits) & (reading.range_m <= range_m))
    return annotated, visible


def _r(x: float, decimals: int) -> float:
    v = round(float(x), decimals)
    return 0.0 if v == 0 else v


def build_frame_record(
    scene: SceneTruth,
    t: int,
    *,
    cfg: SimConfig,
    split: str,
    scene_index: int,
    scene_name: str,
    global_frame: int,
) -> dict[str, Any]:
    """The kit record of frame ``t`` of ``scene``."""
    frame = scene.frames[t]
    dec = cfg.kit.decimals
    poses = compute_cav_poses(frame, scene.cav_ids, cfg.kit.lidar_height_m)
    annotated, visible = compute_frame_visibility(frame, scene.cav_ids, poses, cfg)
    local = to_local_boxes(frame.boxes, poses[0])
    x0, x1, y0, y1 = cfg.kit.gt_range_m
    keep = (
        annotated
        & (local[:, 0] >= x0)
        & (local[:, 0] <= x1)
        & (local[:, 1] >= y0)
        & (local[:, 1] <= y1)
    )
    objects = []
    for i in np.flatnonzero(keep):
        b = local[i]
        objects.append(
            {
                "id": int(frame.ids[i]),
                "x": _r(b[0], dec),
                "y": _r(b[1], dec),
                "z": _r(b[2], dec),
                "l": _r(b[3], dec),
                "w": _r(b[4], dec),
                "h": _r(b[5], dec),
                "yaw_rad": _r(b[6], dec),
                "class": CLASSES[int(frame.classes[i])],
            }
        )
    visible_to = {
        cav_key(k): [int(frame.ids[i]) for i in np.flatnonzero(keep & vis)]
        for k, vis in enumerate(visible)
    }
    seen = np.zeros(len(keep), dtype=bool)
    for vis in visible:
        seen |= vis
    pose_rec: dict[str, Any] = {
        f"{cav_key(k)}_lidar_to_world": [_r(v, 6) for v in p.reshape(-1)]
        for k, p in enumerate(poses)
    }
    pose_rec["source"] = "sim"
    rel = compute_relative_pose(poses[1], poses[0]) if len(poses) > 1 else None
    return {
        "v": KIT_VERSION,
        "split": split,
        "scene_index": scene_index,
        "scene_name": scene_name,
        "frame": t,
        "global_frame": global_frame,
        "num_frames_in_scene": len(scene.frames),
        "objects": objects,
        "visibility_method": VISIBILITY_METHOD,
        "visible_to": visible_to,
        "visibility_unknown": [],
        "poses": pose_rec,
        "cav1_in_ego": None
        if rel is None
        else {
            "x": _r(rel[0, 3], dec),
            "y": _r(rel[1, 3], dec),
            "yaw_rad": _r(np.arctan2(rel[1, 0], rel[0, 0]), dec),
        },
        "layout": scene.layout,
        "cav_object_ids": {cav_key(k): int(c) for k, c in enumerate(scene.cav_ids)},
    }


def scene_seed(seed: int, split: str, scene_index: int) -> int:
    """Seed of one scene, independent of worker order: hash of (seed, split, index)."""
    digest = hashlib.sha256(f"{seed}:{split}:{scene_index}".encode()).digest()
    return int.from_bytes(digest[:8], "little")


def plan_split(cfg: SimConfig, seed: int, split: str, count: int) -> tuple[ScenePlan, ...]:
    """The stratified scene parameters of a split (``plan.plan_scenes``)."""
    digest = hashlib.sha256(f"{seed}:{split}:plan".encode()).digest()
    return plan_scenes(
        cfg.world, np.random.default_rng(int.from_bytes(digest[:8], "little")), count
    )


SceneJob = tuple[SimConfig, int, str, int, int, int, int, ScenePlan | None]


def simulate_scene_records(args: SceneJob) -> list[str]:
    """Worker: simulate one scene and return its JSON lines (picklable top-level function).

    ``args``: config, seed, split, scene index, frames, CAVs, first global frame, and the
    scene's plan (``None``: layout and density drawn from the scene's own seed)."""
    cfg, seed, split, scene_index, n_frames, n_cavs, global_start, plan = args
    scene = simulate_scene(
        cfg=cfg.world,
        seed=scene_seed(seed, split, scene_index),
        n_frames=n_frames,
        n_cavs=n_cavs,
        layout=plan.layout if plan else None,
        density_scale=plan.density_scale if plan else None,
        crossing_partner=plan.crossing_partner if plan else None,
    )
    name = f"sim_{split}_{scene_index:04d}_{scene.layout}"
    return [
        json.dumps(
            build_frame_record(
                scene,
                t,
                cfg=cfg,
                split=split,
                scene_index=scene_index,
                scene_name=name,
                global_frame=global_start + t,
            ),
            separators=(",", ":"),
        )
        for t in range(n_frames)
    ]


def write_jsonl_gz(path: Path, lines: Iterable[str]) -> str:
    """Write lines deterministically (gzip mtime 0); return the file's sha256."""
    buf = io.BytesIO()
    with gzip.GzipFile(filename="", mode="wb", fileobj=buf, mtime=0) as gz:
        for line in lines:
            gz.write(line.encode() + b"\n")
    data = buf.getvalue()
    path.write_bytes(data)
    return hashlib.sha256(data).hexdigest()


def generate_kit(
    *,
    out_dir: Path,
    n_scenes: int,
    n_frames: int,
    seed: int,
    n_cavs: int = 2,
    cfg: SimConfig | None = None,
    val_fraction: float = 0.2,
    workers: int = 1,
    progress: Any = None,
    profile: str = "realistic",
) -> dict[str, Any]:
    """Simulate a train/val kit into ``out_dir``; returns (and writes) the manifest.

    Kits hold ground truth and ray-cast visibility; ``profile`` (a detection profile name) is
    recorded with its parameters as the default for turning frames into scene JSON.
    """
    from gmark_rdf.perception.detection import get_profile

    det = dataclasses.asdict(get_profile(profile))
    cfg = cfg or SimConfig()
    if n_scenes < 1 or n_frames < 1 or n_cavs < 2:
        raise InputError("need scenes >= 1, frames >= 1 and agents >= 2")
    n_val = round(n_scenes * val_fraction) if n_scenes > 1 else 0
    splits = {"train": n_scenes - n_val, "val": n_val}
    out_dir.mkdir(parents=True, exist_ok=True)
    manifest: dict[str, Any] = {
        "kit_version": KIT_VERSION,
        "generator": "gmark_rdf.sim",
        "seed": seed,
        "agents": n_cavs,
        "frames_per_scene": n_frames,
        "config": cfg.to_dict(),
        "detection_profile": det,
        "files": {},
    }
    for split, count in splits.items():
        if count == 0:
            continue
        plans = plan_split(cfg, seed, split, count)
        jobs: list[SceneJob] = [
            (cfg, seed, split, i, n_frames, n_cavs, i * n_frames, plans[i]) for i in range(count)
        ]
        lines: list[str] = []
        if workers > 1:
            with ProcessPoolExecutor(max_workers=workers) as pool:
                for chunk in pool.map(simulate_scene_records, jobs):
                    lines.extend(chunk)
                    if progress is not None:
                        progress.update(1)
        else:
            for job in jobs:
                lines.extend(simulate_scene_records(job))
                if progress is not None:
                    progress.update(1)
        sha = write_jsonl_gz(out_dir / f"{split}.jsonl.gz", lines)
        manifest["files"][split] = {
            "file": f"{split}.jsonl.gz",
            "scenes": count,
            "frames": len(lines),
            "sha256": sha,
            "scene_plans": [dataclasses.asdict(plan) for plan in plans],
        }
    (out_dir / "manifest.json").write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    return manifest


def iter_kit_records(path: Path) -> Iterator[dict[str, Any]]:
    """Frames of a kit: ``path`` is a .jsonl.gz file or a directory of them (sorted); each
    record checked as it is read (``scene.adapters.kit_check``: a wrong one is an InputError
    naming ``file:line (scene S, frame F)`` and the field)."""
    files = sorted(path.glob("*.jsonl.gz")) if path.is_dir() else [path]
    if not files or not all(f.is_file() for f in files):
        raise InputError(f"no kit found at {path}", [])
    for f in files:
        n = 0
        try:
            with gzip.open(f, "rt", encoding="utf-8") as fh:
                for line in fh:
                    n += 1
                    if line.strip():
                        yield checked_record(json.loads(line), f"{f}:{n}")
        except (OSError, EOFError, UnicodeDecodeError) as exc:
            raise InputError(f"{f} is not a gzip JSON Lines kit ({exc})") from None
        except (ValueError, RecursionError) as exc:  # JSONDecodeError is a ValueError
            why = exc.msg if isinstance(exc, json.JSONDecodeError) else str(exc)
            raise InputError(
                f"{f} line {n} is not JSON ({why}); kits hold one frame a line"
            ) from None


def load_kit_scene(path: Path, scene_index: int, split: str | None = None) -> list[dict[str, Any]]:
    """All frame records of one scene, ordered by frame; InputError if absent."""
    frames = [
        r
        for r in iter_kit_records(path)
        if r["scene_index"] == scene_index and (split is None or r["split"] == split)
    ]
    if not frames:
        raise InputError(f"scene {scene_index} not found in {path}", [])
    splits = {r["split"] for r in frames}
    if len(splits) > 1:
        raise InputError(
            f"scene {scene_index} exists in splits {sorted(splits)}; pick one with --split", []
        )
    return sorted(frames, key=lambda r: r["frame"])
