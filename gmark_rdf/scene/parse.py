"""Parse scene JSON (version 1) into the canonical :class:`~gmark_rdf.scene.model.Scene`.

Everything wrong with an input is collected and raised at once as a :class:`SceneError` whose
problems each carry a JSON pointer, what was found and what is accepted. Nothing is built
from an invalid scene.
"""

from __future__ import annotations

import itertools
import json
import math
import re
from collections.abc import Callable, Iterator
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import jsonschema_rs
import numpy as np

from gmark_rdf.errors import Problem, SceneError
from gmark_rdf.scene.conform import compile_conformance, encodable
from gmark_rdf.scene.latency import compensate_latency
from gmark_rdf.scene.model import (
    DEFAULT_SENSOR_RANGE_M,
    DEFAULT_SIZE_M,
    DEFAULT_TRAJECTORY_DT_S,
    Agent,
    Frame,
    Observation,
    Pose2D,
    Scene,
    observer_range,
)
from gmark_rdf.scene.schema import (
    MAX_OBSERVATIONS,
    MAX_RANGE_FROM_EGO_M,
    MAX_SPEED_MPS,
    SCENE_ID_PATTERN,
    SCENE_SCHEMA,
)

if TYPE_CHECKING:
    from jsonschema import Draft202012Validator
    from jsonschema.exceptions import ValidationError

_MAX_FOUND_CHARS = 80
_SCENE_ID = re.compile(SCENE_ID_PATTERN.removeprefix("^").removesuffix("$"))


@lru_cache(maxsize=1)
def _conforms() -> Callable[[Any], bool]:
    """The fastest yes (``scene.conform``); its no is only "look closer"."""
    return compile_conformance(SCENE_SCHEMA)


@lru_cache(maxsize=1)
def _fast_validator() -> Any:
    """jsonschema-rs: a fast yes/no on the same schema; the reference validator explains a no."""
    return jsonschema_rs.validator_for(SCENE_SCHEMA)


def _plain_json(raw: Any) -> bool:
    """Finite numbers and encodable text only (a fast C-level check of the whole document)."""
    try:
        json.dumps(raw, allow_nan=False, ensure_ascii=False).encode("utf-8")
    except (ValueError, UnicodeEncodeError):
        return False
    except TypeError:
        return True  # not JSON-shaped at all: the schema check reports it
    return True


@lru_cache(maxsize=1)
def _validator() -> Draft202012Validator:
    from jsonschema import Draft202012Validator  # ~0.1 s to import: only to explain a no

    Draft202012Validator.check_schema(SCENE_SCHEMA)
    return Draft202012Validator(SCENE_SCHEMA)


def _pointer(parts: Iterator[Any] | list[Any] | tuple[Any, ...]) -> str:
    out = ""
    for p in parts:
        out += "/" + str(p).replace("~", "~0").replace("/", "~1")
    return out or "/"


def _show(value: Any) -> str:
    try:
        text = json.dumps(value, allow_nan=True)
    except (TypeError, ValueError):
        text = repr(value)
    return text if len(text) <= _MAX_FOUND_CHARS else text[: _MAX_FOUND_CHARS - 1] + "…"


def _schema_problems(err: ValidationError) -> list[Problem]:
    path = list(err.absolute_path)
    kind = err.validator
    if kind == "required":
        missing = str(err.message).split("'")[1] if "'" in err.message else "?"
        return [Problem(
            pointer=_pointer([*path, missing]), found="missing", expected="a value (required)"
        )]
    if kind == "additionalProperties":  # one error for all the unknown fields of an object
        allowed = sorted(err.schema.get("properties", {}))
        extra = sorted(set(err.instance) - set(allowed)) if isinstance(err.instance, dict) else []
        expected = "only the fields " + ", ".join(allowed)
        return [Problem(pointer=_pointer([*path, name]), found=f"unknown field {name!r}",
                        expected=expected) for name in extra] or [
            Problem(pointer=_pointer(path), found="unknown field", expected=expected)]
    v = err.validator_value
    templates = {
        "type": "a value of type {v}",
        "const": "exactly {v!r}",
        "minimum": "a number >= {v}",
        "maximum": "a number <= {v}",
        "exclusiveMinimum": "a number > {v}",
        "minItems": "at least {v} item(s)",
        "maxItems": "at most {v} item(s)",
        "minLength": "at least {v} character(s)",
        "maxLength": "at most {v} character(s)",
        "pattern": "a string matching {v}",
    }
    if kind == "enum":
        expected = "one of " + ", ".join(map(str, v))
    elif kind in templates:
        expected = templates[str(kind)].format(v=v)
    else:
        expected = err.message
    return [Problem(pointer=_pointer(path), found=_show(err.instance), expected=expected)]


def _unplain_values(value: Any, path: list[Any]) -> Iterator[Problem]:
    """Non-finite numbers and text that is not valid Unicode (lone surrogates), anywhere."""
    if isinstance(value, float) and not math.isfinite(value):
        yield Problem(pointer=_pointer(path), found=repr(value), expected="a finite number")
    elif isinstance(value, str) and not encodable(value):
        yield Problem(
            pointer=_pointer(path),
            found=ascii(value)[:_MAX_FOUND_CHARS],
            expected="valid Unicode text (no lone surrogates)",
        )
    elif isinstance(value, dict):
        for k, v in value.items():
            if isinstance(k, str) and not encodable(k):
                yield Problem(
                    pointer=_pointer(path),
                    found=ascii(k)[:_MAX_FOUND_CHARS],
                    expected="field names of valid Unicode text",
                )
                continue
            yield from _unplain_values(v, [*path, k])
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from _unplain_values(v, [*path, i])


def check_scene_json(raw: Any) -> list[Problem]:
    """Every problem of ``raw`` against the contract; an empty list means it is valid. Three
    schema checks, fastest first: ``scene.conform`` says yes only where the reference validator
    would, jsonschema-rs is the next yes, and the reference validator explains a no."""
    if _conforms()(raw) or (_plain_json(raw) and _fast_validator().is_valid(raw)):
        return _semantic_problems(raw)
    problems = list(_unplain_values(raw, []))
    problems += [p for e in _validator().iter_errors(raw) for p in _schema_problems(e)]
    if problems:
        return _dedupe(problems)
    return _semantic_problems(raw)


def _dedupe(problems: list[Problem]) -> list[Problem]:
    seen: set[tuple[str, str]] = set()
    out = []
    for p in problems:
        if (p.pointer, p.expected) not in seen:
            seen.add((p.pointer, p.expected))
            out.append(p)
    return out


def _semantic_problems(raw: dict[str, Any]) -> list[Problem]:
    problems: list[Problem] = []
    if not _SCENE_ID.fullmatch(raw["scene_id"]):
        # the schema's pattern read as Python's re.search (what the reference validator does)
        # lets its `$` match before a final line break; JSON Schema's `$` does not
        problems.append(
            Problem(
                pointer="/scene_id",
                found=_show(raw["scene_id"]),
                expected=f"a string matching {SCENE_ID_PATTERN} (no line break)",
            )
        )
    frames: list[tuple[str, dict[str, Any]]] = [("", raw)]
    frames += [(f"/history/{i}", f) for i, f in enumerate(raw.get("history", []))]
    for base, frame in frames:
        problems += _frame_problems(base, frame, raw["coordinates"])
    problems += _history_order_problems([f["timestamp_s"] for f in raw.get("history", [])],
                                        raw["timestamp_s"])
    for i, frame in enumerate(raw.get("history", [])):
        for name in ("scene_id", "coordinates"):  # a frame is read in the scene's terms
            if frame.get(name, raw[name]) != raw[name]:
                problems.append(
                    Problem(
                        pointer=f"/history/{i}/{name}",
                        found=_show(frame[name]),
                        expected=f"the scene's own {name} {raw[name]!r} (or no {name})",
                    )
                )
    return problems


def _history_order_problems(times: list[float], t_now: float) -> list[Problem]:
    """The history frames that break "oldest first, each strictly older than the next and than
    the scene": a frame not older than the scene, and the fewest others whose removal leaves the
    rest in order (a longest strictly increasing run of times is kept; of several, the one of the
    earliest frames, so of two swapped frames the later is named). A frame that is too late or
    too early is thus named itself, not the valid frames after it."""
    if all(a < b for a, b in itertools.pairwise([*times, t_now])):
        return []  # the usual case, in order: O(n)
    older = [i for i, t in enumerate(times) if t < t_now]
    kept = [older[k] for k in _earliest_increasing_run([times[i] for i in older])]
    expected = (f"history is oldest first: every frame strictly older than the next one and "
                f"than the scene (timestamp_s {_show(t_now)})")
    problems = []
    for i, t in enumerate(times):
        if i in kept:
            continue
        before = [f"/history/{k} at {_show(times[k])}" for k in kept if k < i][-1:]
        after = [f"/history/{k} at {_show(times[k])}" for k in kept if k > i][:1]
        why = ("not older than the scene" if t >= t_now
               else f"not between {before[0]} and {after[0]}" if before and after
               else f"not later than {before[0]}" if before
               else f"not earlier than {after[0]}")
        problems.append(Problem(pointer=f"/history/{i}/timestamp_s",
                                found=f"{_show(t)}: out of order, {why}", expected=expected))
    return problems


def _earliest_increasing_run(values: list[float]) -> list[int]:
    """Indices of a longest strictly increasing subsequence of ``values``; of several, the one
    whose indices come first (lexicographically). O(n log n)."""
    import bisect

    n = len(values)
    longest_from = [0] * n  # length of the longest increasing run starting at i
    tails: list[float] = []  # tails[k]: the largest start value of a run of length k + 1
    for i in range(n - 1, -1, -1):  # right to left: increasing runs are decreasing -values
        k = bisect.bisect_left(tails, -values[i])
        if k == len(tails):
            tails.append(-values[i])
        else:
            tails[k] = -values[i]
        longest_from[i] = k + 1
    out: list[int] = []
    need = max(longest_from, default=0)
    for i in range(n):
        if longest_from[i] == need and (not out or values[i] > values[out[-1]]):
            out.append(i)
            need -= 1
    return out


def _frame_problems(base: str, frame: dict[str, Any], coordinates: str) -> list[Problem]:
    problems: list[Problem] = []
    agents = frame["agents"]
    egos = [i for i, a in enumerate(agents) if a["role"] == "ego"]
    if len(egos) != 1:
        problems.append(
            Problem(
                pointer=f"{base}/agents",
                found=f"{len(egos)} agents with role 'ego'",
                expected="exactly one agent with role 'ego'",
            )
        )
    seen_agents: dict[str, int] = {}
    seen_obs: dict[str, str] = {}
    n_obs = 0
    for i, agent in enumerate(agents):
        ptr = f"{base}/agents/{i}"
        if agent.get("timestamp_s", frame["timestamp_s"]) > frame["timestamp_s"]:
            problems.append(
                Problem(
                    pointer=f"{ptr}/timestamp_s",
                    found=_show(agent["timestamp_s"]),
                    expected=f"a message time not later than the frame's ({frame['timestamp_s']})",
                )
            )
        if agent["agent_id"] in seen_agents:
            problems.append(
                Problem(
                    pointer=f"{ptr}/agent_id",
                    found=_show(agent["agent_id"]),
                    expected=f"an id not used before (already used by {base}/agents/"
                    f"{seen_agents[agent['agent_id']]})",
                )
            )
        seen_agents.setdefault(agent["agent_id"], i)
        for j, obs in enumerate(agent["observations"]):
            if obs["obs_id"] in seen_obs:
                problems.append(
                    Problem(
                        pointer=f"{ptr}/observations/{j}/obs_id",
                        found=_show(obs["obs_id"]),
                        expected="an id unique in the frame (already used at "
                        f"{seen_obs[obs['obs_id']]})",
                    )
                )
            seen_obs.setdefault(obs["obs_id"], f"{ptr}/observations/{j}")
        n_obs += len(agent["observations"])
    if n_obs > MAX_OBSERVATIONS:
        problems.append(
            Problem(
                pointer=f"{base}/agents",
                found=f"{n_obs} observations",
                expected=f"at most {MAX_OBSERVATIONS} observations in a frame",
            )
        )
    if not problems:
        problems += _range_problems(base, frame, coordinates)
    return problems


def _range_problems(base: str, frame: dict[str, Any], coordinates: str) -> list[Problem]:
    """Positions (poses, observations, plans) more than 1 km from the frame's ego vehicle, and
    velocities (agents', observations') above ``MAX_SPEED_MPS``."""
    problems: list[Problem] = []
    for i, agent in enumerate(frame["agents"]):
        velocities = [(f"{base}/agents/{i}/velocity_mps", agent.get("velocity_mps"))]
        velocities += [
            (f"{base}/agents/{i}/observations/{j}/velocity_mps", o.get("velocity_mps"))
            for j, o in enumerate(agent["observations"])
        ]
        for ptr, v in velocities:
            speed = None if v is None else _distance((v[0], v[1]), (0.0, 0.0))
            if speed is not None and not speed <= MAX_SPEED_MPS:
                problems.append(
                    Problem(
                        pointer=ptr,
                        found=f"a speed of {speed!r} m/s",
                        expected=f"a velocity of at most {MAX_SPEED_MPS:.0f} m/s",
                    )
                )
    ego = next(a for a in frame["agents"] if a["role"] == "ego")["pose"]
    origin = (ego["x_m"], ego["y_m"])  # poses are in the ego frame in both coordinate modes
    for i, agent in enumerate(frame["agents"]):
        pose = _pose(agent) if coordinates == "agent" else None
        points: list[tuple[str, tuple[float, float]]] = [
            (f"{base}/agents/{i}/pose", (agent["pose"]["x_m"], agent["pose"]["y_m"]))
        ]
        points += [
            (f"{base}/agents/{i}/observations/{j}", (o["x_m"], o["y_m"]))
            for j, o in enumerate(agent["observations"])
        ]
        traj = [
            (f"{base}/agents/{i}/planned_trajectory/{k}", (p[0], p[1]))
            for k, p in enumerate(agent.get("planned_trajectory", []))
        ]
        for k, (ptr, xy) in enumerate(points + traj):
            if pose is not None and k > 0:
                with np.errstate(over="ignore", invalid="ignore"):  # huge values: refused below
                    xy = tuple(pose.to_ego(np.array([xy]))[0])
            dist = _distance(xy, origin)
            if not dist <= MAX_RANGE_FROM_EGO_M:  # NaN (inf - inf after a transform) too
                problems.append(
                    Problem(
                        pointer=ptr,
                        found=f"{dist:.1f} m from the ego vehicle",
                        expected=f"a position within {MAX_RANGE_FROM_EGO_M:.0f} m of the ego",
                    )
                )
    return problems


def _distance(xy: tuple[float, float], origin: tuple[float, float]) -> float:
    try:
        return math.hypot(xy[0] - origin[0], xy[1] - origin[1])
    except OverflowError:  # the difference of two huge JSON integers exceeds a double
        return math.inf


def _pose(agent: dict[str, Any]) -> Pose2D:
    p = agent["pose"]
    return Pose2D(x_m=float(p["x_m"]), y_m=float(p["y_m"]), yaw_rad=float(p["yaw_rad"]))


def parse_scene(raw: Any) -> Scene:
    """Validate ``raw`` (decoded JSON) and build the canonical scene, in the ego frame."""
    problems = check_scene_json(raw)
    if problems:
        raise SceneError(f"the scene is not valid ({len(problems)} problem(s))", problems)
    coordinates = raw["coordinates"]
    history = tuple(_build_frame(f, coordinates) for f in raw.get("history", []))
    current = _build_frame(raw, coordinates)
    problems = _compensated_range_problems("", current)
    for i, frame in enumerate(history):
        problems += _compensated_range_problems(f"/history/{i}", frame)
    if problems:
        raise SceneError(f"the scene is not valid ({len(problems)} problem(s))", problems)
    return Scene(
        scene_id=raw["scene_id"],
        coordinates=coordinates,
        current=current,
        history=history,
    )


def _compensated_range_problems(base: str, frame: Frame) -> list[Problem]:
    """Latency compensation moves positions by velocity x age: they must stay within 1 km of
    the (compensated) ego too; the message time stamp is what to blame."""
    problems = []
    ego = frame.ego.pose
    for i, agent in enumerate(frame.agents):
        if not agent.latency_s:
            continue
        xy = [(agent.pose.x_m, agent.pose.y_m), *((o.x_m, o.y_m) for o in agent.observations),
              *map(tuple, agent.planned_trajectory.tolist())]
        far = [d for d in (_distance(p, (ego.x_m, ego.y_m)) for p in xy)
               if not d <= MAX_RANGE_FROM_EGO_M]  # NaN too
        if far:
            problems.append(
                Problem(
                    pointer=f"{base}/agents/{i}/timestamp_s",
                    found=f"a message {agent.latency_s:g} s older than its frame, which moves "
                    f"positions to {max(far, key=lambda d: (d == d, d)):.6g} m from the ego "
                    "vehicle (velocity x age)",
                    expected="a message time whose latency compensation keeps every position "
                    f"within {MAX_RANGE_FROM_EGO_M:.0f} m of the ego",
                )
            )
    return problems


def parse_scene_text(text: str | bytes) -> Scene:
    """Decode JSON text and parse it; malformed JSON is a :class:`SceneError` too."""
    try:
        raw = json.loads(text)
    except (ValueError, UnicodeDecodeError) as exc:  # ValueError: also ints past 4300 digits
        raise SceneError(
            "the scene is not valid JSON",
            [Problem(pointer="/", found=f"invalid JSON: {exc}", expected="a JSON object (UTF-8)")],
        ) from exc
    except RecursionError as exc:  # arrays or objects nested past the decoder's depth
        raise SceneError(
            "the scene is not valid JSON",
            [Problem(pointer="/", found="JSON nested too deeply to decode",
                     expected="a JSON object (UTF-8) as SCENE_FORMAT.md nests it")],
        ) from exc
    return parse_scene(raw)


def _build_frame(raw: dict[str, Any], coordinates: str) -> Frame:
    t = float(raw["timestamp_s"])
    agents = tuple(compensate_latency(_build_agent(a, coordinates, t), t) for a in raw["agents"])
    return Frame(timestamp_s=t, agents=agents)


def _build_agent(raw: dict[str, Any], coordinates: str, frame_t_s: float) -> Agent:
    pose = _pose(raw)
    to_ego = coordinates == "agent"
    observations = tuple(
        _build_observation(o, raw["agent_id"], pose, to_ego) for o in raw["observations"]
    )
    traj = np.asarray(raw.get("planned_trajectory", []), dtype=np.float64).reshape(-1, 2)
    if to_ego and len(traj):
        traj = pose.to_ego(traj)
    velocity = raw.get("velocity_mps")
    vel: tuple[float, float] | None = None
    if velocity is not None:
        vel = (float(velocity[0]), float(velocity[1]))
        if to_ego:
            vel = pose.rotate(vel)
    return Agent(
        agent_id=raw["agent_id"],
        role=raw["role"],
        pose=pose,
        velocity_mps=vel,
        sensor_range_m=float(raw.get("sensor_range_m", DEFAULT_SENSOR_RANGE_M)),
        planned_trajectory=traj,
        trajectory_dt_s=float(raw.get("trajectory_dt_s", DEFAULT_TRAJECTORY_DT_S)),
        observations=observations,
        timestamp_s=float(raw.get("timestamp_s", frame_t_s)),
    )


def _build_observation(
    raw: dict[str, Any], agent_id: str, pose: Pose2D, to_ego: bool
) -> Observation:
    cls = raw["class"]
    length, width, height = DEFAULT_SIZE_M[cls]
    x, y = float(raw["x_m"]), float(raw["y_m"])
    yaw = float(raw.get("yaw_rad", 0.0))
    velocity = raw.get("velocity_mps")
    vel = (float(velocity[0]), float(velocity[1])) if velocity is not None else None
    if to_ego:
        c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
        x, y = c * x - s * y + pose.x_m, s * x + c * y + pose.y_m
        yaw += pose.yaw_rad
        if vel is not None:
            vel = pose.rotate(vel)
    return Observation(
        obs_id=raw["obs_id"],
        agent_id=agent_id,
        cls=cls,
        x_m=x,
        y_m=y,
        z_m=float(raw.get("z_m", 0.0)),
        length_m=float(raw.get("length_m", length)),
        width_m=float(raw.get("width_m", width)),
        height_m=float(raw.get("height_m", height)),
        yaw_rad=yaw,
        confidence=float(raw["confidence"]),
        velocity_mps=vel,
        track_id=raw.get("track_id"),
        flags=tuple(raw.get("flags", ())),
        range_m=observer_range(x, y, pose),
    )
