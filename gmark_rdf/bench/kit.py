"""Kit frames (``shared/data/v2v4real_gt`` format): reading and typed parsing.

A kit is gzip JSON Lines, one frame per line (``scene_index, frame, global_frame, objects,
visible_to, poses``). ``load_kit_frames(path)`` accepts one ``.jsonl.gz`` (or plain ``.jsonl``)
file or a directory holding several; frames come back as the dicts read, ordered by
(scene_index, frame). ``parse_kit_frame(d)`` turns one dict into a typed ``KitFrame`` (numpy
arrays, poses as float32 4×4 or None). ``compute_kit_source(frames)`` says whether a kit is real
V2V4Real data or simulated, from what its frames declare; ``describe_kit_inputs`` words it for
result tables.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gmark_rdf.bench.jsonl import iter_json_lines
from gmark_rdf.errors import InputError, Problem

#: A kit frame as read from JSON (raw boundary data; ``parse_kit_frame`` types it).
JsonDict = dict[str, Any]

_OBJECT_KEYS: tuple[str, ...] = ("x", "y", "z", "l", "w", "h", "yaw_rad")


@dataclass(frozen=True, slots=True, kw_only=True)
class KitFrame:
    """One kit frame. ``boxes`` (N, 7): x, y, z, l, w, h, yaw_rad in CAV_EGO's LiDAR frame."""

    scene_index: int
    frame: int
    global_frame: int
    ids: np.ndarray
    boxes: np.ndarray
    visible_ego: frozenset[int]
    visible_cav1: frozenset[int]
    pose_ego: np.ndarray | None
    pose_cav1: np.ndarray | None

    @property
    def has_poses(self) -> bool:
        return self.pose_ego is not None and self.pose_cav1 is not None

    def visible_to(self, asker: str) -> frozenset[int]:
        return self.visible_ego if asker == "ego" else self.visible_cav1


def _files(path: Path) -> list[Path]:
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.name.endswith((".jsonl.gz", ".jsonl")))
        if not files:
            raise InputError(f"{path} holds no .jsonl.gz kit file; pass a kit file or its folder")
        return files
    if not path.exists():
        raise InputError(f"{path}: no such kit file or folder")
    return [path]


def load_kit_frames(path: str | Path) -> list[JsonDict]:
    """Every frame dict of a kit file or folder, ordered by (scene_index, frame)."""
    frames: list[JsonDict] = []
    for f in _files(Path(path)):
        for i, d in iter_json_lines(f, what="one frame object per line"):
            if not isinstance(d, dict):
                raise InputError(f"{f}: line {i + 1} is not a frame object")
            frames.append(d)
    frames.sort(key=lambda d: (_int(d.get("scene_index")), _int(d.get("frame"))))
    return frames


def _int(v: object) -> int:
    return v if isinstance(v, int) and not isinstance(v, bool) else -1


def _pose(v: object, pointer: str, problems: list[Problem]) -> np.ndarray | None:
    if v is None:
        return None
    ok = (
        isinstance(v, list)
        and len(v) == 16
        and all(
            isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) for x in v
        )
    )
    if not ok:
        problems.append(Problem(pointer=pointer, found=repr(v)[:60], expected="16 finite numbers"))
        return None
    return np.asarray(v, dtype=np.float32).reshape(4, 4)


def parse_kit_frame(d: JsonDict, index: int = 0) -> KitFrame:
    """Typed frame; InputError lists every wrong field with a pointer ``/<index>/...``."""
    problems: list[Problem] = []
    p = f"/{index}"
    ints: dict[str, Any] = {}
    for key in ("scene_index", "frame"):
        v = d.get(key)
        if isinstance(v, bool) or not isinstance(v, int):
            problems.append(Problem(pointer=f"{p}/{key}", found=repr(v), expected="an integer"))
        ints[key] = v
    g = d.get("global_frame", ints.get("frame"))
    objs = d.get("objects")
    ids: list[int] = []
    boxes: list[list[float]] = []
    if not isinstance(objs, list):
        problems.append(Problem(pointer=f"{p}/objects", found=repr(objs)[:40], expected="a list"))
        objs = []
    for j, o in enumerate(objs):
        if not isinstance(o, dict) or not isinstance(o.get("id"), int):
            problems.append(
                Problem(
                    pointer=f"{p}/objects/{j}",
                    found=repr(o)[:60],
                    expected="{id, x, y, z, l, w, h, yaw_rad}",
                )
            )
            continue
        vals: list[Any] = [o.get(k, 0.0 if k == "z" else None) for k in _OBJECT_KEYS]
        if not all(isinstance(x, int | float) and math.isfinite(x) for x in vals):
            problems.append(
                Problem(
                    pointer=f"{p}/objects/{j}",
                    found=repr(o)[:60],
                    expected="finite numbers x, y, l, w, h, yaw_rad",
                )
            )
            continue
        ids.append(int(o["id"]))
        boxes.append([float(x) for x in vals])
    vis = d.get("visible_to") or {}
    if not isinstance(vis, dict):
        problems.append(
            Problem(
                pointer=f"{p}/visible_to",
                found=repr(vis)[:40],
                expected="{ego: [ids], cav1: [ids]}",
            )
        )
        vis = {}
    poses = d.get("poses")
    pose_e = pose_1 = None
    if isinstance(poses, dict):
        pose_e = _pose(poses.get("ego_lidar_to_world"), f"{p}/poses/ego_lidar_to_world", problems)
        pose_1 = _pose(poses.get("cav1_lidar_to_world"), f"{p}/poses/cav1_lidar_to_world", problems)
    elif poses is not None:
        problems.append(
            Problem(pointer=f"{p}/poses", found=repr(poses)[:40], expected="object or null")
        )
    if problems:
        raise InputError(f"kit frame {index} is malformed", problems)
    return KitFrame(
        scene_index=int(ints["scene_index"]),
        frame=int(ints["frame"]),
        global_frame=g if isinstance(g, int) else int(ints["frame"]),
        ids=np.asarray(ids, dtype=np.int64),
        boxes=np.asarray(boxes, dtype=np.float64).reshape(-1, 7),
        visible_ego=frozenset(int(i) for i in vis.get("ego", []) or []),
        visible_cav1=frozenset(int(i) for i in vis.get("cav1", []) or []),
        pose_ego=pose_e,
        pose_cav1=pose_1,
    )


def parse_kit_frames(frames: Iterable[JsonDict]) -> list[KitFrame]:
    return [parse_kit_frame(d, i) for i, d in enumerate(frames)]


# --- where a kit comes from ---------------------------------------------------------------------

KIT_SOURCE_REAL = "real"
KIT_SOURCE_SIMULATED = "simulated"
KIT_SOURCE_UNKNOWN = "unknown"
#: ``v`` of the V2V4Real GT kit converter (``shared/data/v2v4real_gt/README.md``).
REAL_KIT_VERSIONS: frozenset[str] = frozenset({"1.0.0"})
#: ``v`` prefix of every kit ``gmark sim`` writes (``gmark_rdf/sim/KIT_FORMAT.md``).
SIM_KIT_VERSION_PREFIX = "sim-"
SIM_VISIBILITY_METHOD = "sim_raycast"


@dataclass(frozen=True, slots=True, kw_only=True)
class KitSource:
    """Where a kit's frames come from. ``kind``: ``real`` (V2V4Real ground truth), ``simulated``
    (``gmark sim``) or ``unknown``; ``split``: the one split its frames name, else None;
    ``evidence``: the frame fields that decided it."""

    kind: str
    split: str | None
    kit_versions: tuple[str, ...]
    evidence: str

    def to_dict(self) -> dict[str, object]:
        d = asdict(self)
        d["kit_versions"] = list(self.kit_versions)
        return d


def compute_kit_source(frames: Sequence[JsonDict]) -> KitSource:
    """Real or simulated, from the frames themselves (never from the file name).

    Simulated: every frame's ``v`` starts with ``sim-`` (what ``gmark sim`` writes). Real: every
    ``v`` is a V2V4Real GT kit version (``1.0.0``) and every frame names a ``visibility_method``
    other than the simulator's ray cast (the V2V4Real converter always writes one). Anything
    else — mixed versions, frames without ``v`` or ``visibility_method`` — is ``unknown``.
    """
    versions = tuple(sorted({str(f.get("v")) for f in frames}))
    splits = {f.get("split") for f in frames}
    split = next(iter(splits)) if len(splits) == 1 and isinstance(next(iter(splits)), str) else None
    methods = {f.get("visibility_method") for f in frames}

    def source(kind: str, evidence: str) -> KitSource:
        return KitSource(kind=kind, split=split, kit_versions=versions, evidence=evidence)

    if not frames:
        return source(KIT_SOURCE_UNKNOWN, "the kit has no frames")
    if all(str(f.get("v", "")).startswith(SIM_KIT_VERSION_PREFIX) for f in frames):
        return source(KIT_SOURCE_SIMULATED, f"kit version {', '.join(versions)} (gmark sim)")
    if (
        set(versions) <= REAL_KIT_VERSIONS
        and None not in methods
        and SIM_VISIBILITY_METHOD not in methods
    ):
        return source(
            KIT_SOURCE_REAL,
            f"kit version {', '.join(versions)} with visibility from "
            f"{', '.join(sorted(str(m) for m in methods))}",
        )
    return source(
        KIT_SOURCE_UNKNOWN,
        f"kit versions {', '.join(versions)}, visibility methods "
        f"{', '.join(sorted(str(m) for m in methods))}: neither all gmark sim nor all V2V4Real",
    )


def describe_kit_inputs(manifest: Mapping[str, object]) -> str:
    """The inputs of a bench folder in words: ``simulated <profile> detections`` or
    ``real V2V4Real <split> frames, <profile> detections`` (from the manifest's kit source)."""
    kit = manifest.get("kit")
    src = kit.get("source") if isinstance(kit, Mapping) else None
    kind = src.get("kind") if isinstance(src, Mapping) else None
    profile = manifest.get("profile")
    if kind == KIT_SOURCE_SIMULATED:
        return f"simulated {profile} detections"
    if kind == KIT_SOURCE_REAL:
        split = src.get("split") if isinstance(src, Mapping) else None
        return f"real V2V4Real {split or 'mixed-split'} frames, {profile} detections"
    return f"{profile} detections on a kit of unrecorded origin"
