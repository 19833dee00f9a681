"""The kit record check (KIT_FORMAT.md, "What a kit record must hold"): every reader of a kit
(``bench.kit.load_kit_frames`` for ``gmark bench``, ``sim.kit.iter_kit_records`` for ``gmark
sim``) refuses a wrong record with an InputError naming ``file:line (scene S, frame F)``, the
field as a JSON pointer inside the record, what was found and what is accepted."""

from __future__ import annotations

import math
import re
from typing import Any, TypeGuard

import numpy as np

from gmark_rdf.errors import InputError, Problem
from gmark_rdf.perception.detection import CLASSES as DETECTION_CLASSES
from gmark_rdf.scene.schema import MAX_RANGE_FROM_EGO_M

#: A kit frame as read from JSON (raw boundary data; ``bench.kit.parse_kit_frame`` types it).
JsonDict = dict[str, Any]

OBJECT_KEYS: tuple[str, ...] = ("x", "y", "z", "l", "w", "h", "yaw_rad")


def checked_record(d: Any, where: str) -> JsonDict:
    """``d``, one record read at ``where`` (``file:line``), if it is a frame object every field
    of which holds (``kit_record_problems``); else the InputError naming it."""
    if not isinstance(d, dict):
        raise InputError(
            f"{where} is not a frame object",
            [Problem(pointer="", found=repr(d)[:60], expected="one frame object a line")],
        )
    problems = kit_record_problems(d)
    if problems:
        raise record_error(where, d, problems)
    return d


def record_error(where: str, d: JsonDict, problems: list[Problem]) -> InputError:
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
#: a LiDAR->world translation beyond this is no Earth-fixed frame (1e12 m was read as one);
#: UTM northings and ECEF coordinates stay below it
MAX_WORLD_M = 1.0e7
#: a pose's 3x3 block must be a rotation to this tolerance (kits round poses to 6 decimals)
ROTATION_TOLERANCE = 1.0e-3
UNAVAILABLE_VISIBILITY = "unavailable"
_CAV_KEY = re.compile(r"^(ego|cav[1-9][0-9]*)$")
_POSE_SUFFIX = "_lidar_to_world"


def _is_number(x: object) -> TypeGuard[float]:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _is_int(x: object) -> TypeGuard[int]:
    return isinstance(x, int) and not isinstance(x, bool)


def _is_id(x: object) -> bool:
    """An object id: an integer, or a float with an integral value (read as that integer)."""
    return _is_int(x) or (_is_number(x) and float(x).is_integer())


def _found(v: object) -> str:
    return repr(v)[:60]


def _object_problems(o: object, p: str) -> list[Problem]:
    if not isinstance(o, dict):
        return [Problem(pointer=p, found=_found(o), expected="{id, x, y, z, l, w, h, yaw_rad}")]
    out = []
    if not _is_int(o.get("id")):
        out.append(Problem(pointer=f"{p}/id", found=_found(o.get("id")), expected="an integer"))
    for k in OBJECT_KEYS:
        v = o.get(k, 0.0 if k == "z" else None)
        if k in ("x", "y", "z"):
            ok, want = _is_number(v), "a finite number of metres"
        elif k == "yaw_rad":
            ok, want = _is_number(v), "a finite number of radians"
        else:  # 0 is a size the scene contract allows (length_m >= 0)
            ok, want = _is_number(v) and 0 <= v <= MAX_BOX_SIZE_M, (
                f"a size from 0 to {MAX_BOX_SIZE_M:.0f} m"
            )
        if not ok:
            out.append(Problem(pointer=f"{p}/{k}", found=_found(v), expected=want))
    x, y = o.get("x"), o.get("y")
    if _is_number(x) and _is_number(y) and not math.hypot(x, y) <= MAX_FROM_EGO_M:
        out.append(
            Problem(
                pointer=f"{p}",
                found=f"a box {math.hypot(x, y):.6g} m from CAV_EGO",
                expected=f"a box within {MAX_FROM_EGO_M:.0f} m of CAV_EGO (SCENE_FORMAT.md)",
            )
        )
    cls = o.get("class")
    if cls is not None and cls not in DETECTION_CLASSES:
        out.append(
            Problem(
                pointer=f"{p}/class",
                found=_found(cls),
                expected=f"one of {', '.join(DETECTION_CLASSES)} (absent or null: car)",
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
    off = float(np.abs(r.T @ r - np.eye(3)).max())
    wrong = (
        f"its 3x3 block is {off:.3g} from a rotation (R^T R - I; tolerance {ROTATION_TOLERANCE:g})"
        if not off <= ROTATION_TOLERANCE
        else "its 3x3 block is a reflection (determinant < 0)"
        if not np.linalg.det(r) > 0
        else f"its last row is {m[3].tolist()}"
        if not np.abs(m[3] - (0.0, 0.0, 0.0, 1.0)).max() <= 1e-6
        else None
    )
    if wrong is not None:
        return [
            Problem(
                pointer=p,
                found=wrong,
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
        elif ids is not None and not (isinstance(ids, list) and all(_is_id(i) for i in ids)):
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
    within 1 km of CAV_EGO, sizes in [0, 100] m, a detection class or none; ``visible_to``
    null or lists of integer ids; poses null or rigid transforms within 1e7 m, the CAVs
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
