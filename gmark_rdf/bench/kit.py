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

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from gmark_rdf.bench.jsonl import iter_json_lines
from gmark_rdf.errors import InputError, Problem
from gmark_rdf.scene.adapters.kit_check import (
    OBJECT_KEYS,
    checked_record,
    has_known_visibility,
    kit_record_problems,
    record_error,
)
from gmark_rdf.scene.adapters.kit_check import (
    JsonDict as JsonDict,  # re-exported: the bench modules type kit frames with it
)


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
    #: False when the frame cannot say what each CAV perceives (``has_known_visibility``)
    visibility_known: bool = True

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
    """Every frame dict of a kit file or folder, ordered by (scene_index, frame).

    Each record is checked as it is read (``kit_record_problems``): a wrong field is an
    InputError naming ``file:line (scene S, frame F)`` and the field; so is a (scene_index,
    frame) that two lines share (both are named)."""
    frames: list[JsonDict] = []
    seen: dict[tuple[int, int], str] = {}
    for f in _files(Path(path)):
        for i, d in iter_json_lines(f, what="one frame object per line"):
            where = f"{f}:{i + 1}"
            d = checked_record(d, where)
            key = (int(d["scene_index"]), int(d["frame"]))
            if key in seen:
                raise InputError(
                    f"{where} (scene {key[0]}, frame {key[1]}) repeats the frame of {seen[key]}: "
                    "each (scene_index, frame) appears once in a kit (a folder's split files "
                    "restart their scene indices: pass one split file)",
                    [Problem(pointer="/frame", found=str(key[1]), expected="a frame not seen")],
                )
            seen[key] = where
            frames.append(d)
    frames.sort(key=lambda d: (int(d["scene_index"]), int(d["frame"])))
    return frames


def _pose(v: object) -> np.ndarray | None:
    return None if v is None else np.asarray(v, dtype=np.float32).reshape(4, 4)


def parse_kit_frame(d: JsonDict, index: int = 0) -> KitFrame:
    """Typed frame; InputError lists every wrong field (``kit_record_problems``) with a
    pointer ``/<index>/...`` (``load_kit_frames`` has checked its records, naming file:line)."""
    problems = kit_record_problems(d)
    if problems:
        raise record_error(
            f"kit frame {index}",
            d,
            [replace(q, pointer=f"/{index}{q.pointer}") for q in problems],
        )
    objs = d["objects"]
    boxes = [[float(o.get(k, 0.0)) for k in OBJECT_KEYS] for o in objs]
    vis = d.get("visible_to") or {}
    poses = d.get("poses") or {}
    g = d.get("global_frame")
    return KitFrame(
        scene_index=int(d["scene_index"]),
        frame=int(d["frame"]),
        global_frame=g if isinstance(g, int) else int(d["frame"]),
        ids=np.asarray([int(o["id"]) for o in objs], dtype=np.int64),
        boxes=np.asarray(boxes, dtype=np.float64).reshape(-1, 7),
        visible_ego=frozenset(int(i) for i in vis.get("ego", []) or []),
        visible_cav1=frozenset(int(i) for i in vis.get("cav1", []) or []),
        pose_ego=_pose(poses.get("ego_lidar_to_world")),
        pose_cav1=_pose(poses.get("cav1_lidar_to_world")),
        visibility_known=has_known_visibility(d),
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
