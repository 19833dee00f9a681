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
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, TypeGuard

import numpy as np

from gmark_rdf.bench.jsonl import iter_json_lines
from gmark_rdf.errors import InputError, Problem
from gmark_rdf.perception.detection import CLASSES as DETECTION_CLASSES
from gmark_rdf.scene.schema import MAX_RANGE_FROM_EGO_M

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
            if not isinstance(d, dict):
                raise InputError(
                    f"{where} is not a frame object",
                    [Problem(pointer="", found=repr(d)[:60], expected="one frame object a line")],
                )
            problems = kit_record_problems(d)
            if problems:
                raise _record_error(where, d, problems)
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


def _record_error(where: str, d: JsonDict, problems: list[Problem]) -> InputError:
    first = problems[0]
    more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
    return InputError(
        f"{where} (scene {d.get('scene_index')!r}, frame {d.get('frame')!r}): {first.pointer} is "
        f"{first.found}; expected {first.expected}{more}",
        problems,
    )


# --- the kit record check (KIT_FORMAT.md, "What a kit record must hold") -----------------------

#: a box or CAV farther than this from CAV_EGO cannot enter a scene (SCENE_FORMAT.md's rule)
MAX_FROM_EGO_M = MAX_RANGE_FROM_EGO_M
#: no road user is larger: a larger box size is a unit or encoding error
MAX_BOX_SIZE_M = 100.0
#: a LiDAR->world translation beyond this is no Earth-fixed frame (1e12 m was read as one)
MAX_WORLD_M = 1.0e6
#: a pose's 3x3 block must be a rotation to this tolerance (kits round poses to 6 decimals)
ROTATION_TOLERANCE = 1.0e-3
UNAVAILABLE_VISIBILITY = "unavailable"
_CAV_KEY = re.compile(r"^(ego|cav[1-9][0-9]*)$")
_POSE_SUFFIX = "_lidar_to_world"


def _is_number(x: object) -> TypeGuard[float]:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _is_int(x: object) -> TypeGuard[int]:
    return isinstance(x, int) and not isinstance(x, bool)


def _found(v: object) -> str:
    return repr(v)[:60]


def _object_problems(o: object, p: str) -> list[Problem]:
    if not isinstance(o, dict):
        return [Problem(pointer=p, found=_found(o), expected="{id, x, y, z, l, w, h, yaw_rad}")]
    out = []
    if not _is_int(o.get("id")):
        out.append(Problem(pointer=f"{p}/id", found=_found(o.get("id")), expected="an integer"))
    for k in _OBJECT_KEYS:
        v = o.get(k, 0.0 if k == "z" else None)
        if k in ("x", "y", "z"):
            ok, want = _is_number(v) and abs(v) <= MAX_FROM_EGO_M, (
                f"a finite number of metres within {MAX_FROM_EGO_M:.0f} m of CAV_EGO"
            )
        elif k == "yaw_rad":
            ok, want = _is_number(v), "a finite number of radians"
        else:
            ok, want = _is_number(v) and 0 < v <= MAX_BOX_SIZE_M, (
                f"a size of more than 0 and at most {MAX_BOX_SIZE_M:.0f} m"
            )
        if not ok:
            out.append(Problem(pointer=f"{p}/{k}", found=_found(v), expected=want))
    cls = o.get("class")
    if cls is not None and cls not in DETECTION_CLASSES:
        out.append(
            Problem(
                pointer=f"{p}/class",
                found=_found(cls),
                expected=f"one of {', '.join(DETECTION_CLASSES)} (or no class: car)",
            )
        )
    return out


def _pose_problems(v: object, p: str) -> list[Problem]:
    """A pose is null or 16 finite numbers, row-major 4x4: a rotation, a translation within
    ``MAX_WORLD_M`` and the last row (0, 0, 0, 1)."""
    if v is None:
        return []
    if not (isinstance(v, list) and len(v) == 16 and all(_is_number(x) for x in v)):
        return [Problem(pointer=p, found=_found(v), expected="null or 16 finite numbers")]
    m = np.asarray(v, dtype=np.float64).reshape(4, 4)
    r = m[:3, :3]
    if not (
        np.abs(r.T @ r - np.eye(3)).max() <= ROTATION_TOLERANCE
        and np.linalg.det(r) > 0
        and np.abs(m[3] - (0.0, 0.0, 0.0, 1.0)).max() <= 1e-6
    ):
        return [
            Problem(
                pointer=p,
                found=_found(v),
                expected="a rigid LiDAR->world transform (a rotation block, last row 0 0 0 1)",
            )
        ]
    if not np.abs(m[:3, 3]).max() <= MAX_WORLD_M:
        return [
            Problem(
                pointer=p,
                found=f"translation {_found(m[:3, 3].tolist())}",
                expected=f"a translation of at most {MAX_WORLD_M:.0e} m per axis",
            )
        ]
    return []


def _poses_problems(poses: object) -> list[Problem]:
    if poses is None:
        return []
    if not isinstance(poses, dict):
        return [Problem(pointer="/poses", found=_found(poses), expected="an object or null")]
    out: list[Problem] = []
    cavs = []
    for key, v in poses.items():
        if not key.endswith(_POSE_SUFFIX):
            continue
        cav = key[: -len(_POSE_SUFFIX)]
        if not _CAV_KEY.match(cav):
            out.append(
                Problem(
                    pointer=f"/poses/{key}",
                    found=_found(key),
                    expected="ego_, cav1_, cav2_, ... _lidar_to_world",
                )
            )
            continue
        cavs.append(cav)
        out += _pose_problems(v, f"/poses/{key}")
    numbers = sorted(0 if c == "ego" else int(c[3:]) for c in cavs)
    if numbers and numbers != list(range(len(numbers))):
        out.append(
            Problem(
                pointer="/poses",
                found=", ".join(sorted(cavs)),
                expected="CAVs numbered ego, cav1, cav2, ... without a gap",
            )
        )
    if out:
        return out
    ego = poses.get("ego" + _POSE_SUFFIX)
    for cav in cavs:
        v = poses.get(cav + _POSE_SUFFIX)
        if ego is None or v is None:
            continue
        d = math.hypot(v[3] - ego[3], v[7] - ego[7])
        if not d <= MAX_FROM_EGO_M:
            out.append(
                Problem(
                    pointer=f"/poses/{cav}{_POSE_SUFFIX}",
                    found=f"{d:.6g} m from CAV_EGO",
                    expected=f"a CAV within {MAX_FROM_EGO_M:.0f} m of CAV_EGO",
                )
            )
    return out


def _visible_to_problems(vis: object) -> list[Problem]:
    """``visible_to`` is absent, null (unknown visibility) or {cav: [ids]}."""
    if vis is None:
        return []
    if not isinstance(vis, dict):
        return [
            Problem(
                pointer="/visible_to", found=_found(vis), expected="{ego: [ids], cav1: [ids]}"
            )
        ]
    out = []
    for cav, ids in vis.items():
        if not _CAV_KEY.match(str(cav)):
            out.append(
                Problem(pointer=f"/visible_to/{cav}", found=_found(cav), expected="ego, cav1, ...")
            )
        elif ids is not None and not (isinstance(ids, list) and all(_is_int(i) for i in ids)):
            out.append(
                Problem(
                    pointer=f"/visible_to/{cav}",
                    found=_found(ids),
                    expected="a list of object ids (integers) or null",
                )
            )
    return out


def kit_record_problems(d: JsonDict) -> list[Problem]:
    """Every wrong field of one kit record, pointers relative to the record (KIT_FORMAT.md):
    integer ``scene_index``/``frame`` >= 0; objects with an integer id, finite coordinates
    within 1 km of CAV_EGO, sizes in (0, 100] m, a detection class or none; ``visible_to``
    null or lists of integer ids; poses null or rigid transforms within 1e6 m, the CAVs
    numbered without a gap and within 1 km of CAV_EGO."""
    out: list[Problem] = []
    for key in ("scene_index", "frame"):
        v = d.get(key)
        if not (_is_int(v) and v >= 0):
            out.append(Problem(pointer=f"/{key}", found=_found(v), expected="an integer >= 0"))
    g = d.get("global_frame")
    if g is not None and not _is_int(g):
        out.append(Problem(pointer="/global_frame", found=_found(g), expected="an integer"))
    for key in ("scene_name", "visibility_method"):
        v = d.get(key)
        if v is not None and not isinstance(v, str):
            out.append(Problem(pointer=f"/{key}", found=_found(v), expected="a string"))
    objs = d.get("objects")
    if not isinstance(objs, list):
        out.append(Problem(pointer="/objects", found=_found(objs), expected="a list"))
    else:
        for j, o in enumerate(objs):
            out += _object_problems(o, f"/objects/{j}")
    out += _visible_to_problems(d.get("visible_to"))
    out += _poses_problems(d.get("poses"))
    own = d.get("cav_object_ids")
    if own is not None and not (
        isinstance(own, dict) and all(v is None or _is_int(v) for v in own.values())
    ):
        out.append(
            Problem(pointer="/cav_object_ids", found=_found(own), expected="{cav: object id}")
        )
    return out


def has_known_visibility(d: JsonDict) -> bool:
    """The record says which boxes CAV_EGO and CAV_1 perceive: ``visibility_method`` is not
    ``unavailable`` and ``visible_to`` holds an ``ego`` and a ``cav1`` list."""
    vis = d.get("visible_to")
    return (
        d.get("visibility_method") != UNAVAILABLE_VISIBILITY
        and isinstance(vis, dict)
        and all(isinstance(vis.get(c), list) for c in ("ego", "cav1"))
    )


def _pose(v: object) -> np.ndarray | None:
    return None if v is None else np.asarray(v, dtype=np.float32).reshape(4, 4)


def parse_kit_frame(d: JsonDict, index: int = 0) -> KitFrame:
    """Typed frame; InputError lists every wrong field (``kit_record_problems``) with a
    pointer ``/<index>/...`` (``load_kit_frames`` has checked its records, naming file:line)."""
    problems = kit_record_problems(d)
    if problems:
        raise _record_error(
            f"kit frame {index}",
            d,
            [replace(q, pointer=f"/{index}{q.pointer}") for q in problems],
        )
    objs = d["objects"]
    boxes = [[float(o.get(k, 0.0)) for k in _OBJECT_KEYS] for o in objs]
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
