"""A set of messages ↔ a scene: the message set (JSON envelope) that ``gmark build``,
``gmark answer`` and ``POST /kg`` take beside scene JSON.

    scene_to_message_set(raw_scene) -> envelope dict       (gmark msg encode)
    message_set_to_scene(envelope) -> scene JSON dict      (what the parser then reads)
    is_message_set(raw) -> bool
    body_kind(raw) -> "messages" | "scene" | None           what a document evidently is

The envelope is what a receiver holds when it fuses: for each frame (oldest first, the current
frame last) its time and the messages received for it, one per CAV, and which station is the
receiver itself (the ego)::

    {"format": "gmark-v2x-set", "version": 1, "scene_id": "demo-0001", "ego_station_id": 42,
     "frames": [{"timestamp_s": 12.3, "messages": ["<base64 UPER>", ...]}]}

``timestamp_s`` may be left out: the ego's message time is then the frame's. Station ids are
the CRC-32 of the agent id (the same vehicle keeps its id across frames and scenes); the agent
id itself travels as the message's station label.

Refusals (:class:`~gmark_rdf.errors.MessageError`) name the message (``/frames/F/messages/M``
and its station) and the field; a set with any bad message is refused whole, so a frame is
never half-applied. The decoded scene is parsed as the scene contract reads it, and each of
its problems is reported at the message and the message's own field (gmark-v2x.asn) it comes
from (``/frames/F/messages/M/perceivedObjects/objects/3/confidence``), the error naming the
first one's message, station id and label; envelope fields keep their pointer (``/scene_id``,
``/frames/F/timestamp_s``).
"""

from __future__ import annotations

import base64
import binascii
import zlib
from typing import Any, Final

from gmark_rdf.comm.codec import (
    MessageContent,
    decode_message,
    encode_agent,
    message_to_agent,
    peek_station_id,
    station_label,
)
from gmark_rdf.errors import MessageError, Problem, SceneError

FORMAT: Final = "gmark-v2x-set"
VERSION: Final = 1
MEDIA_TYPE: Final = "application/vnd.gmark.v2x+json"
MAX_FRAMES: Final = 64


def station_id(agent_id: str) -> int:
    """A vehicle's station id: CRC-32 of its agent id (stable across frames and scenes)."""
    return zlib.crc32(agent_id.encode("utf-8"))


def is_message_set(raw: Any) -> bool:
    return isinstance(raw, dict) and raw.get("format") == FORMAT


def body_kind(raw: Any) -> str | None:
    """What a decoded JSON document evidently is, by its top-level shape, however broken
    inside: ``"messages"`` (its ``format`` is :data:`FORMAT`, or it has ``frames`` and no
    ``agents``), ``"scene"`` (``agents`` and neither ``frames`` nor ``format``), else None."""
    if not isinstance(raw, dict):
        return None
    if raw.get("format") == FORMAT or ("frames" in raw and "agents" not in raw):
        return "messages"
    if "agents" in raw and "frames" not in raw and "format" not in raw:
        return "scene"
    return None


def scene_to_message_set(raw: dict[str, Any]) -> dict[str, Any]:
    """Every CAV's message of every frame of a scene JSON (checked against the contract)."""
    from gmark_rdf.scene import check_scene_json

    problems = check_scene_json(raw)
    if problems:
        raise SceneError(f"the scene is not valid ({len(problems)} problem(s))", problems)
    coordinates = raw["coordinates"]
    frames = [*((f"/history/{i}", f) for i, f in enumerate(raw.get("history", []))), ("", raw)]
    ego_id = next(a["agent_id"] for a in raw["agents"] if a["role"] == "ego")
    ids: dict[int, str] = {}
    out_frames = []
    for base, frame in frames:
        messages = []
        for i, agent in enumerate(frame["agents"]):
            where = f"{base}/agents/{i}"
            sid = station_id(agent["agent_id"])
            if ids.setdefault(sid, agent["agent_id"]) != agent["agent_id"]:
                raise MessageError("two agents share a station id", [Problem(
                    pointer=f"{where}/agent_id", found=agent["agent_id"],
                    expected=f"an agent id whose CRC-32 differs from {ids[sid]!r}'s")])
            if agent["role"] == "ego" and agent["agent_id"] != ego_id:
                raise MessageError("a history frame has another ego", [Problem(
                    pointer=f"{where}/role", found=agent["agent_id"],
                    expected=f"the scene's ego {ego_id!r} as every frame's ego")])
            data = encode_agent(agent, float(frame["timestamp_s"]), sid, coordinates, where)
            messages.append(base64.b64encode(data).decode("ascii"))
        out_frames.append({"timestamp_s": frame["timestamp_s"], "messages": messages})
    return {"format": FORMAT, "version": VERSION, "scene_id": raw["scene_id"],
            "ego_station_id": station_id(ego_id), "frames": out_frames}


def message_bytes(envelope: dict[str, Any]) -> list[list[bytes]]:
    """The messages of each frame as bytes (the envelope's shape checked)."""
    problems = _envelope_problems(envelope)
    if problems:
        raise MessageError(f"the message set is not valid ({len(problems)} problem(s)); first: "
                           f"{problems[0].pointer}: {problems[0].found}, expected "
                           f"{problems[0].expected}", problems)
    out = []
    for f, frame in enumerate(envelope["frames"]):
        row = []
        for m, text in enumerate(frame["messages"]):
            try:
                row.append(base64.b64decode(text, validate=True))
            except (binascii.Error, ValueError) as exc:
                raise MessageError(f"message /frames/{f}/messages/{m} is not base64", [Problem(
                    pointer=f"/frames/{f}/messages/{m}", found=f"{text[:40]!r}",
                    expected=f"base64 of one UPER message ({exc})")]) from exc
        out.append(row)
    return out


def message_set_to_scene(envelope: dict[str, Any]) -> dict[str, Any]:
    """The scene JSON (``coordinates: "ego"``) the message set describes, parsed as the scene
    contract reads it with every problem reported at its message and field."""
    frames_bytes = message_bytes(envelope)
    ego = envelope["ego_station_id"]
    frames: list[dict[str, Any]] = []
    decoded: list[list[MessageContent]] = []
    for f, row in enumerate(frames_bytes):
        contents = [decode_message(data, f"/frames/{f}/messages/{m}") for m, data in
                    enumerate(row)]
        stations = [c["header"]["stationId"] for c in contents]
        _check_stations(f, stations, ego)
        agents = [message_to_agent(c, "ego" if s == ego else "partner")
                  for c, s in zip(contents, stations, strict=True)]
        t = envelope["frames"][f].get("timestamp_s")
        if t is None:
            t = next(a["timestamp_s"] for a in agents if a["role"] == "ego")
        labels = [station_label(c) for c in contents]
        if len(set(labels)) != len(labels):
            dup = next(m for m, x in enumerate(labels) if labels.index(x) != m)
            raise MessageError(f"message /frames/{f}/messages/{dup} repeats an agent", [Problem(
                pointer=f"/frames/{f}/messages/{dup}/management/stationLabel", found=labels[dup],
                expected="one message per agent in a frame")])
        frames.append({"timestamp_s": t, "agents": agents})
        decoded.append(contents)
    *history, current = frames
    scene = {"version": 1, "scene_id": envelope["scene_id"], "timestamp_s":
             current["timestamp_s"], "coordinates": "ego", "agents": current["agents"]}
    if history:
        scene["history"] = history
    _check_scene(scene, _Where(envelope, decoded))
    return scene


def _check_stations(f: int, stations: list[int], ego: int) -> None:
    seen: dict[int, int] = {}
    for m, s in enumerate(stations):
        if s in seen:
            raise MessageError(f"message /frames/{f}/messages/{m} (station {s}) repeats a "
                               "station", [Problem(
                                   pointer=f"/frames/{f}/messages/{m}/header/stationId",
                                   found=str(s), expected="one message per station in a "
                                   f"frame (already at /frames/{f}/messages/{seen[s]})")])
        seen[s] = m
    if ego not in seen:
        raise MessageError(f"frame /frames/{f} has no message of the ego station {ego}", [Problem(
            pointer=f"/frames/{f}/messages", found=f"stations {sorted(seen)}",
            expected=f"a message of the ego station {ego} (ego_station_id) in every frame")])


def _check_scene(scene: dict[str, Any], where: _Where) -> None:
    """Parse the decoded scene as ``parse_scene`` does (the contract, then what only parsing
    finds: latency compensation past 1 km), its problems moved to the messages."""
    from gmark_rdf.scene import parse_scene

    try:
        parse_scene(scene)
    except SceneError as exc:
        mapped = [Problem(pointer=where.pointer(p.pointer), found=p.found, expected=p.expected)
                  for p in exc.problems]
        first = mapped[0]
        raise MessageError(f"the messages do not make a valid scene ({len(mapped)} "
                           f"problem(s)); first: {where.name(first.pointer)}: {first.found}",
                           mapped) from None


# Scene-JSON fields of an agent / an observation -> the message's fields (gmark-v2x.asn) that
# carry them; "*" maps any list index.
_AGENT_FIELDS: Final = {
    "agent_id": "management/stationLabel", "role": "header/stationId",
    "pose": "management/referencePose", "pose/x_m": "management/referencePose/x",
    "pose/y_m": "management/referencePose/y", "pose/yaw_rad": "management/referencePose/yaw",
    "timestamp_s": "management/referenceTime", "velocity_mps": "management/stationVelocity",
    "velocity_mps/0": "management/stationVelocity/vx",
    "velocity_mps/1": "management/stationVelocity/vy",
    "sensor_range_m": "sensorInformation/range", "trajectory_dt_s": "plan/timeStep",
    "planned_trajectory": "plan/waypoints", "planned_trajectory/*": "plan/waypoints/*",
    "planned_trajectory/*/0": "plan/waypoints/*/dx",
    "planned_trajectory/*/1": "plan/waypoints/*/dy",
    "observations": "perceivedObjects/objects",
}
_OBJECT_FIELDS: Final = {
    "": "position", "class": "classification", "x_m": "position/xOffset",
    "y_m": "position/yOffset", "z_m": "position/z", "length_m": "dimensions/length",
    "width_m": "dimensions/width", "height_m": "dimensions/height", "yaw_rad": "yaw",
    "confidence": "confidence", "velocity_mps": "velocity", "velocity_mps/0": "velocity/vx",
    "velocity_mps/1": "velocity/vy", "track_id": "trackId", "flags": "flags",
}


class _Where:
    """Pointers into the decoded scene -> pointers into the message set (the message and its
    own field), and the name of a message (its index, station id and label)."""

    def __init__(self, envelope: dict[str, Any], decoded: list[list[MessageContent]]) -> None:
        self.envelope, self.decoded = envelope, decoded

    def pointer(self, pointer: str) -> str:
        """``/history/1/agents/2/pose/x_m`` -> ``/frames/1/messages/2/management/referencePose/
        x``; ``/agents/0/…`` -> ``/frames/<last>/messages/0/…``; ``/scene_id`` stays."""
        parts = [p for p in pointer.split("/") if p]
        if parts in (["scene_id"], ["history"]):
            return "/frames" if parts == ["history"] else pointer
        frame = len(self.decoded) - 1
        if parts[:1] == ["history"] and len(parts) > 1 and parts[1].isdigit():
            frame, parts = int(parts[1]), parts[2:]
        if parts[:1] == ["agents"] and len(parts) > 1 and parts[1].isdigit():
            field = self._field(frame, int(parts[1]), parts[2:]) if parts[2:] else ""
            return f"/frames/{frame}/messages/{parts[1]}" + (f"/{field}" if field else "")
        if parts == ["agents"]:
            return f"/frames/{frame}/messages"
        if parts == ["timestamp_s"] and self.envelope["frames"][frame].get("timestamp_s") is None:
            ego = next(m for m, c in enumerate(self.decoded[frame])
                       if c["header"]["stationId"] == self.envelope["ego_station_id"])
            return f"/frames/{frame}/messages/{ego}/management/referenceTime"  # the frame's time
        return f"/frames/{frame}" + "".join(f"/{p}" for p in parts)

    def _field(self, frame: int, m: int, parts: list[str]) -> str:
        if parts[:1] == ["observations"] and len(parts) > 1 and parts[1].isdigit():
            rest = "/".join(parts[2:])
            if rest == "obs_id":
                objects = self.decoded[frame][m]["perceivedObjects"]["objects"]
                j = int(parts[1])
                rest = "objectLabel" if j < len(objects) and "objectLabel" in objects[j] \
                    else "objectId"
            return f"perceivedObjects/objects/{parts[1]}/" + _OBJECT_FIELDS.get(rest, rest)
        exact = "/".join(parts)
        if exact in _AGENT_FIELDS or len(parts) < 2 or not parts[1].isdigit():
            return _AGENT_FIELDS.get(exact, exact)
        starred = _AGENT_FIELDS.get("/".join([parts[0], "*", *parts[2:]]))  # a list item
        return exact if starred is None else starred.replace("*", parts[1])

    def name(self, pointer: str) -> str:
        """A pointer of the message set for people: ``message /frames/F/messages/M (station S,
        'label'), field f/g`` for a message's pointer, else the pointer itself."""
        parts = pointer.split("/")
        if len(parts) < 5 or parts[1:4:2] != ["frames", "messages"]:
            return pointer
        content = self.decoded[int(parts[2])][int(parts[4])]
        field = "/".join(parts[5:])
        return (f"message /frames/{parts[2]}/messages/{parts[4]} (station "
                f"{content['header']['stationId']}, {station_label(content)!r})"
                + (f", field {field}" if field else ""))


_ENVELOPE_FIELDS: Final = ("format", "version", "scene_id", "ego_station_id", "frames")


def _envelope_problems(env: Any) -> list[Problem]:
    if not isinstance(env, dict):
        return [Problem(pointer="/", found=type(env).__name__, expected="a JSON object")]
    problems = [Problem(pointer=f"/{k}", found=f"unknown field {k!r}",
                        expected="only the fields " + ", ".join(_ENVELOPE_FIELDS))
                for k in env if k not in _ENVELOPE_FIELDS]

    def need(ok: bool, pointer: str, found: Any, expected: str) -> None:
        if not ok:
            problems.append(Problem(pointer=pointer, found=repr(found)[:80], expected=expected))

    need(env.get("format") == FORMAT, "/format", env.get("format"), f"exactly {FORMAT!r}")
    need(env.get("version") == VERSION and type(env.get("version")) is int, "/version",
         env.get("version"), f"exactly {VERSION} (this decoder's message-set version)")
    need(isinstance(env.get("scene_id"), str), "/scene_id", env.get("scene_id"),
         "the scene id (a string; SCENE_FORMAT.md)")
    sid = env.get("ego_station_id")
    need(type(sid) is int and 0 <= sid <= 0xFFFF_FFFF, "/ego_station_id", sid,
         "the receiver's station id, an integer 0..4294967295")
    frames = env.get("frames")
    if not (isinstance(frames, list) and 1 <= len(frames) <= MAX_FRAMES):
        need(False, "/frames", frames, f"a list of 1 to {MAX_FRAMES} frames, oldest first")
        return problems
    for f, frame in enumerate(frames):
        if not isinstance(frame, dict) or set(frame) - {"timestamp_s", "messages"}:
            need(False, f"/frames/{f}", frame, "an object with messages and timestamp_s")
            continue
        t = frame.get("timestamp_s")
        need(t is None or (type(t) in (int, float) and abs(t) < 1e15), f"/frames/{f}/timestamp_s",
             t, "the frame's time in seconds (a number), or nothing: the ego's message time")
        msgs = frame.get("messages")
        need(isinstance(msgs, list) and len(msgs) >= 1 and all(isinstance(m, str) for m in msgs),
             f"/frames/{f}/messages", msgs, "a list of base64 strings, one message per CAV")
    return problems


def message_set_json_schema() -> dict[str, Any]:
    """The envelope as JSON Schema (the OpenAPI body of ``POST /kg`` as :data:`MEDIA_TYPE`)."""
    return {
        "title": "gmark V2X message set, version 1",
        "description": "The messages a receiver fuses: per frame (oldest first, the current "
        "frame last) one base64 UPER message (gmark_rdf/comm/gmark-v2x.asn) per CAV, and the "
        "receiver's own station id. Decoded into a scene JSON (coordinates \"ego\").",
        "type": "object",
        "required": ["format", "version", "scene_id", "ego_station_id", "frames"],
        "additionalProperties": False,
        "properties": {
            "format": {"const": FORMAT},
            "version": {"const": VERSION},
            "scene_id": {"type": "string"},
            "ego_station_id": {"type": "integer", "minimum": 0, "maximum": 0xFFFF_FFFF},
            "frames": {"type": "array", "minItems": 1, "maxItems": MAX_FRAMES, "items": {
                "type": "object", "required": ["messages"], "additionalProperties": False,
                "properties": {
                    "timestamp_s": {"type": "number", "description": "the frame's time; "
                                    "default: the ego's message time"},
                    "messages": {"type": "array", "minItems": 1, "items": {
                        "type": "string", "contentEncoding": "base64",
                        "contentMediaType": "application/octet-stream"}}}}},
        },
    }


def message_set_bytes_to_scene(data: bytes) -> dict[str, Any]:
    """:func:`message_set_to_scene` of a JSON document (an HTTP body)."""
    import json

    try:
        raw = json.loads(data)
    except (ValueError, RecursionError) as exc:  # RecursionError: nested too deeply
        raise MessageError("the message set is not valid JSON", [Problem(
            pointer="/", found=f"invalid JSON: {exc}",
            expected="a message set JSON object (gmark msg encode)")]) from exc
    return message_set_to_scene(raw)


def describe_message_set(envelope: dict[str, Any]) -> dict[str, Any]:
    """What ``gmark msg inspect`` prints: the envelope with each message decoded in units."""
    from gmark_rdf.comm.codec import message_to_readable

    frames = []
    for f, row in enumerate(message_bytes(envelope)):
        messages = [message_to_readable(decode_message(d, f"/frames/{f}/messages/{m}"), len(d))
                    for m, d in enumerate(row)]
        frames.append({"timestamp_s": envelope["frames"][f].get("timestamp_s"),
                       "messages": messages})
    return {"format": FORMAT, "version": VERSION, "scene_id": envelope["scene_id"],
            "ego_station_id": envelope["ego_station_id"], "frames": frames}


__all__ = ["FORMAT", "MEDIA_TYPE", "VERSION", "body_kind", "describe_message_set",
           "is_message_set", "message_bytes", "message_set_bytes_to_scene",
           "message_set_json_schema",
           "message_set_to_scene", "peek_station_id", "scene_to_message_set",
           "station_id"]
