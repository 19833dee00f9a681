"""One agent's evidence ↔ one UPER message (``gmark-v2x.asn``, version 1).

    encode_agent(agent, frame_t_s, station_id, coordinates, where) -> bytes
    decode_message(data, where) -> MessageContent (integers of the wire, as decoded)
    message_to_agent(content, role) -> scene-JSON agent dict (``coordinates: "ego"``)
    message_to_readable(content) -> the message in units, for ``gmark msg inspect``

``agent`` is a scene-JSON agent dict of a valid scene (:func:`~gmark_rdf.scene.
check_scene_json`), read in the scene's ``coordinates``: positions become offsets from the
sender's pose along the shared frame's axes (the CPM's convention), rounded to the module's
steps (:mod:`gmark_rdf.comm`). A value the message cannot carry (a box past 65 m, a negative
message time, an unknown flag past 16 of them, …) is a :class:`~gmark_rdf.errors.MessageError`
naming the agent and the field; nothing is clamped.

Decoding refuses, each as a :class:`~gmark_rdf.errors.MessageError` naming the message and the
field: a message over :data:`MAX_MESSAGE_BYTES`, one whose version (the first 10 bits, fixed
across versions) is not :data:`PROTOCOL_VERSION` or whose message id is not
:data:`MESSAGE_ID`, one that ends early (truncated), and one with bytes the value does not
account for (trailing or non-canonical bits: the decoded value is re-encoded and must give the
same bytes).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any, Final

from gmark_rdf.errors import MessageError, Problem

ASN_PATH: Final = Path(__file__).with_name("gmark-v2x.asn")
PDU: Final = "GmarkV2xMessage"
PROTOCOL_VERSION: Final = 1
MESSAGE_ID: Final = 200
MAX_MESSAGE_BYTES: Final = 262_144  # 4,095 objects with every extension stay below it

MM: Final = 1000.0  # positions, sizes, speeds: millimetres (per second)
ANGLE: Final = 10_000.0  # 0.0001 rad
CONFIDENCE: Final = 10_000.0
RANGE: Final = 100.0  # centimetres
MS: Final = 1000.0
ANGLE_LIMIT: Final = 3.2  # |angle| <= 3.2 rad is sent as it is; others wrapped into (-pi, pi]

CLASSES: Final = ("car", "truck", "bus", "motorcycle", "bicycle", "pedestrian", "unknown")
KNOWN_FLAGS: Final = {"ground_truth_box": "groundTruthBox",
                      "partner_pose_estimated": "partnerPoseEstimated", "clutter": "clutter"}
_FLAG_NAMES: Final = {v: k for k, v in KNOWN_FLAGS.items()}
DEFAULT_SENSOR_RANGE_M: Final = 100.0  # as gmark_rdf.scene.model (numpy-free here)
DEFAULT_TRAJECTORY_DT_S: Final = 0.5
_DEFAULT_SIZE_M: Final = {
    "car": (4.6, 1.9, 1.6), "truck": (8.0, 2.5, 3.2), "bus": (12.0, 2.6, 3.2),
    "motorcycle": (2.2, 0.8, 1.4), "bicycle": (1.8, 0.6, 1.5), "pedestrian": (0.6, 0.6, 1.7),
    "unknown": (1.0, 1.0, 1.0),
}

MessageContent = dict[str, Any]


@cache
def _spec() -> Any:
    import asn1tools  # ~0.1 s to import: only for commands that read or write messages

    return asn1tools.compile_files(str(ASN_PATH), "uper")


@dataclass(frozen=True, slots=True)
class _Ranges:
    """Bounds of the module's integer types (checked before encoding, so a refusal names the
    scene's field and not asn1tools' internals)."""

    pose: tuple[int, int] = (-8_388_608, 8_388_607)
    offset: tuple[int, int] = (-4_194_304, 4_194_303)
    z: tuple[int, int] = (-32_768, 32_767)
    size: tuple[int, int] = (0, 65_535)
    speed: tuple[int, int] = (-131_072, 131_071)
    angle: tuple[int, int] = (-32_000, 32_000)
    time: tuple[int, int] = (0, 4_398_046_511_103)
    range: tuple[int, int] = (1, 1_000_000)
    step: tuple[int, int] = (1, 65_535)


R: Final = _Ranges()


class _Encoder:
    """The message of one agent; ``where`` names the agent in refusals (``/agents/1``)."""

    def __init__(self, where: str) -> None:
        self.where = where
        self.problems: list[Problem] = []

    def q(self, value: float, scale: float, bounds: tuple[int, int], field: str, unit: str
          ) -> int:
        n = round(value * scale)
        if not bounds[0] <= n <= bounds[1]:
            lo, hi = bounds[0] / scale, bounds[1] / scale
            self.problems.append(Problem(
                pointer=f"{self.where}/{field}", found=f"{value!r}",
                expected=f"a value from {lo:g} to {hi:g} {unit} (what the message carries)"))
            return bounds[0]
        return int(n)

    def angle(self, value: float, field: str) -> int:
        if abs(value) > ANGLE_LIMIT:
            value = math.atan2(math.sin(value), math.cos(value))
        return self.q(value, ANGLE, R.angle, field, "rad")

    def velocity(self, v: tuple[float, float], field: str) -> dict[str, int]:
        return {"vx": self.q(v[0], MM, R.speed, f"{field}/0", "m/s"),
                "vy": self.q(v[1], MM, R.speed, f"{field}/1", "m/s")}


def _rotate(yaw: float, x: float, y: float) -> tuple[float, float]:
    c, s = math.cos(yaw), math.sin(yaw)
    return c * x - s * y, s * x + c * y


def encode_agent(agent: dict[str, Any], frame_t_s: float, station_id: int, coordinates: str,
                 where: str) -> bytes:
    """The UPER message of one scene-JSON agent (of a valid scene read in ``coordinates``)."""
    enc = _Encoder(where)
    pose = agent["pose"]
    px, py, pyaw = float(pose["x_m"]), float(pose["y_m"]), float(pose["yaw_rad"])
    to_shared = coordinates == "agent"
    pose_mm = (enc.q(px, MM, R.pose, "pose/x_m", "m"), enc.q(py, MM, R.pose, "pose/y_m", "m"))

    def offset(x: float, y: float, field: str) -> dict[str, int]:
        if to_shared:  # agent frame -> shared frame, as the parser maps it
            x, y = _rotate(pyaw, x, y)
            x, y = x + px, y + py
        # the absolute position rounded, minus the rounded pose: exact on a millimetre grid
        return {"xOffset": enc.q(x, MM, (R.offset[0] + pose_mm[0], R.offset[1] + pose_mm[0]),
                                 f"{field}/x_m", "m") - pose_mm[0],
                "yOffset": enc.q(y, MM, (R.offset[0] + pose_mm[1], R.offset[1] + pose_mm[1]),
                                 f"{field}/y_m", "m") - pose_mm[1]}

    management: dict[str, Any] = {
        "referenceTime": enc.q(float(agent.get("timestamp_s", frame_t_s)), MS, R.time,
                               "timestamp_s", "s"),
        "referencePose": {"x": pose_mm[0], "y": pose_mm[1], "yaw": enc.angle(pyaw, "pose/yaw_rad")},
        "stationLabel": agent["agent_id"],
    }
    if (v := agent.get("velocity_mps")) is not None:
        v = _rotate(pyaw, v[0], v[1]) if to_shared else v
        management["stationVelocity"] = enc.velocity(v, "velocity_mps")
    objects = [_encode_object(enc, agent["agent_id"], j, o, offset, pyaw if to_shared else 0.0)
               for j, o in enumerate(agent["observations"])]
    message: dict[str, Any] = {
        "header": {"protocolVersion": PROTOCOL_VERSION, "messageId": MESSAGE_ID,
                   "stationId": station_id},
        "management": management,
        "sensorInformation": {"range": enc.q(
            float(agent.get("sensor_range_m", DEFAULT_SENSOR_RANGE_M)), RANGE, R.range,
            "sensor_range_m", "m")},
        "perceivedObjects": {"objects": objects},
    }
    plan = agent.get("planned_trajectory", [])
    dt = float(agent.get("trajectory_dt_s", DEFAULT_TRAJECTORY_DT_S))
    if plan or dt != DEFAULT_TRAJECTORY_DT_S:
        wps = [offset(p[0], p[1], f"planned_trajectory/{k}") for k, p in enumerate(plan)]
        message["plan"] = {
            "timeStep": enc.q(dt, MS, R.step, "trajectory_dt_s", "s"),
            "waypoints": [{"dx": w["xOffset"], "dy": w["yOffset"]} for w in wps],
        }
    if len(objects) > 4095:
        enc.problems.append(Problem(pointer=f"{where}/observations", found=f"{len(objects)}",
                                    expected="at most 4095 observations in one message"))
    if enc.problems:
        raise MessageError(f"agent {agent['agent_id']!r} cannot be sent as a message "
                           f"({len(enc.problems)} problem(s))", enc.problems)
    data: bytes = _spec().encode(PDU, message, check_constraints=True)
    return data


_TRACK = re.compile(r"-t(0|[1-9][0-9]{0,9})")
_OBS = re.compile(r"/(0|[1-9][0-9]{0,4})")


def _number_after(text: str, prefix: str, pattern: re.Pattern[str], limit: int) -> int | None:
    """``n`` when ``text`` is ``prefix`` + the pattern's canonical number ``n`` <= ``limit``."""
    if not text.startswith(prefix):
        return None
    m = pattern.fullmatch(text, len(prefix))
    return int(m.group(1)) if m and int(m.group(1)) <= limit else None


def _encode_object(enc: _Encoder, agent_id: str, j: int, o: dict[str, Any], offset: Any,
                   yaw_to_shared: float) -> dict[str, Any]:
    field = f"observations/{j}"
    cls = o["class"]
    length, width, height = _DEFAULT_SIZE_M[cls]
    number = _number_after(o["obs_id"], agent_id, _OBS, 65_535)
    out: dict[str, Any] = {
        "objectId": j if number is None else number,
        "classification": cls,
        "confidence": enc.q(float(o["confidence"]), CONFIDENCE, (0, 10_000),
                            f"{field}/confidence", ""),
        "position": {**offset(float(o["x_m"]), float(o["y_m"]), field),
                     "z": enc.q(float(o.get("z_m", 0.0)), MM, R.z, f"{field}/z_m", "m")},
        "dimensions": {
            "length": enc.q(float(o.get("length_m", length)), MM, R.size, f"{field}/length_m", "m"),
            "width": enc.q(float(o.get("width_m", width)), MM, R.size, f"{field}/width_m", "m"),
            "height": enc.q(float(o.get("height_m", height)), MM, R.size, f"{field}/height_m",
                            "m"),
        },
        "yaw": enc.angle(float(o.get("yaw_rad", 0.0)) + yaw_to_shared, f"{field}/yaw_rad"),
    }
    if number is None:
        out["objectLabel"] = o["obs_id"]
    if (v := o.get("velocity_mps")) is not None:
        out["velocity"] = enc.velocity(_rotate(yaw_to_shared, v[0], v[1]), f"{field}/velocity_mps")
    if (track := o.get("track_id")) is not None:
        n = _number_after(track, agent_id, _TRACK, 4_294_967_295)
        out["trackId"] = ("label", track) if n is None else ("number", n)
    flags = o.get("flags", [])
    if len(flags) > 16:
        enc.problems.append(Problem(pointer=f"{enc.where}/{field}/flags", found=f"{len(flags)}",
                                    expected="at most 16 flags"))
    elif flags:
        out["flags"] = [("known", KNOWN_FLAGS[f]) if f in KNOWN_FLAGS else ("label", f)
                        for f in flags]
    return out


# --- decoding --------------------------------------------------------------------------------


def decode_message(data: bytes, where: str) -> MessageContent:
    """The decoded message (``where`` names it in refusals: ``/frames/0/messages/1``)."""
    if len(data) > MAX_MESSAGE_BYTES:
        raise _refused(where, "/", f"{len(data)} bytes",
                       f"a message of at most {MAX_MESSAGE_BYTES} bytes", "is too long", data)
    if len(data) < 2:
        raise _refused(where, "/header", f"{len(data)} byte(s)",
                       "a message header (protocol version, message id, station id)",
                       "is truncated")
    head = int.from_bytes(data[:3].ljust(3, b"\0"), "big")
    version, message_id = (head >> 14) & 0xFF, (head >> 6) & 0xFF
    if version != PROTOCOL_VERSION:
        raise _refused(where, "/header/protocolVersion", str(version),
                       f"protocol version {PROTOCOL_VERSION} (gmark-v2x.asn)",
                       "has an unsupported version", data)
    if message_id != MESSAGE_ID:
        raise _refused(where, "/header/messageId", str(message_id),
                       f"message id {MESSAGE_ID} (a gmark evidence message)", "is not ours", data)
    import asn1tools

    spec = _spec()
    try:
        content: MessageContent = spec.decode(PDU, data, check_constraints=True)
    except Exception as exc:  # bytes from outside: any decoder failure is a refusal
        # asn1tools raises its own errors, and plain ones (UnicodeDecodeError for text that is
        # not UTF-8, NotImplementedError for extension bitmaps past 64 bits, …)
        field, reason = _asn1_location(exc) if isinstance(exc, asn1tools.Error) else (
            "/", f"{type(exc).__name__}: {exc}")
        truncated = isinstance(exc, asn1tools.codecs.OutOfDataError)
        raise _refused(where, field, reason,
                       "a complete message" if truncated else "a well-formed message",
                       "is truncated" if truncated else "is malformed", data) from exc
    try:
        again = spec.encode(PDU, content)
    except asn1tools.Error as exc:  # e.g. an enumeration value added by a later version
        field, reason = _asn1_location(exc)
        raise _refused(where, field, reason, "values this decoder knows (gmark-v2x.asn)",
                       "is malformed", data) from exc
    if again != data:
        raise _refused(where, "/", f"{len(data)} bytes, of which the message uses {len(again)}"
                       if len(again) <= len(data) else f"{len(data)} non-canonical bytes",
                       "exactly the bytes of one message (no trailing bytes)", "is malformed", data)
    return content


def _asn1_location(exc: Exception) -> tuple[str, str]:
    """(JSON pointer of the field, what went wrong) from an asn1tools error."""
    text = str(exc).split(" [", 1)[0]
    path, _, reason = text.partition(": ")
    parts = path.split(".")[1:] if path.startswith(PDU) else []
    return "/" + "/".join(parts), reason or text


def peek_station_id(data: bytes) -> int | None:
    """The sender's station id from the header's fixed bits, when the message holds them."""
    if len(data) < 7:
        return None
    return (int.from_bytes(data[:7], "big") >> 6) & 0xFFFF_FFFF


def _refused(where: str, field: str, found: str, expected: str, why: str,
             data: bytes = b"") -> MessageError:
    pointer = where + (field if field != "/" else "")
    station = peek_station_id(data)
    named = f"message {where or '#0'}" + (f" (station {station})" if station is not None else "")
    return MessageError(f"{named} {why}: {pointer or '/'}",
                        [Problem(pointer=pointer or "/", found=found, expected=expected)])


def station_label(content: MessageContent) -> str:
    label: str | None = content["management"].get("stationLabel")
    return label if label is not None else f"station-{content['header']['stationId']}"


def _xy(mm_pose: tuple[int, int], dx: int, dy: int) -> list[float]:
    return [(mm_pose[0] + dx) / MM, (mm_pose[1] + dy) / MM]


def message_to_agent(content: MessageContent, role: str) -> dict[str, Any]:
    """The scene-JSON agent (``coordinates: "ego"``) a message describes."""
    m = content["management"]
    pose = m["referencePose"]
    mm = (pose["x"], pose["y"])
    agent_id = station_label(content)
    agent: dict[str, Any] = {
        "agent_id": agent_id,
        "role": role,
        "pose": {"x_m": mm[0] / MM, "y_m": mm[1] / MM, "yaw_rad": pose["yaw"] / ANGLE},
        "timestamp_s": m["referenceTime"] / MS,
        "sensor_range_m": content["sensorInformation"]["range"] / RANGE,
    }
    if (v := m.get("stationVelocity")) is not None:
        agent["velocity_mps"] = [v["vx"] / MM, v["vy"] / MM]
    if (plan := content.get("plan")) is not None:
        agent["planned_trajectory"] = [_xy(mm, w["dx"], w["dy"]) for w in plan["waypoints"]]
        agent["trajectory_dt_s"] = plan["timeStep"] / MS
    agent["observations"] = [_object(agent_id, mm, o) for o in
                             content["perceivedObjects"]["objects"]]
    return agent


def _object(agent_id: str, mm: tuple[int, int], o: dict[str, Any]) -> dict[str, Any]:
    p, d = o["position"], o["dimensions"]
    x, y = _xy(mm, p["xOffset"], p["yOffset"])
    out: dict[str, Any] = {
        "obs_id": o.get("objectLabel", f"{agent_id}/{o['objectId']}"),
        "class": o["classification"],
        "x_m": x, "y_m": y, "z_m": p["z"] / MM,
        "length_m": d["length"] / MM, "width_m": d["width"] / MM, "height_m": d["height"] / MM,
        "yaw_rad": o["yaw"] / ANGLE,
        "confidence": o["confidence"] / CONFIDENCE,
    }
    if (v := o.get("velocity")) is not None:
        out["velocity_mps"] = [v["vx"] / MM, v["vy"] / MM]
    if (t := o.get("trackId")) is not None:
        out["track_id"] = f"{agent_id}-t{t[1]}" if t[0] == "number" else t[1]
    if (flags := o.get("flags")) is not None:
        out["flags"] = [_FLAG_NAMES[v] if k == "known" else v for k, v in flags]
    return out


def message_to_readable(content: MessageContent, size_bytes: int) -> dict[str, Any]:
    """The message in units (offsets from the reference pose), for people and for the size of
    "the same message as JSON"."""
    m = content["management"]
    pose = m["referencePose"]
    out: dict[str, Any] = {
        "protocol_version": content["header"]["protocolVersion"],
        "station_id": content["header"]["stationId"],
        "station_label": m.get("stationLabel"),
        "bytes": size_bytes,
        "reference_time_s": m["referenceTime"] / MS,
        "reference_pose": {"x_m": pose["x"] / MM, "y_m": pose["y"] / MM,
                           "yaw_rad": pose["yaw"] / ANGLE},
        "sensor_range_m": content["sensorInformation"]["range"] / RANGE,
    }
    if (v := m.get("stationVelocity")) is not None:
        out["velocity_mps"] = [v["vx"] / MM, v["vy"] / MM]
    out["perceived_objects"] = [_readable_object(o) for o in
                                content["perceivedObjects"]["objects"]]
    if (plan := content.get("plan")) is not None:
        out["plan"] = {"time_step_s": plan["timeStep"] / MS,
                       "waypoint_offsets_m": [[w["dx"] / MM, w["dy"] / MM]
                                              for w in plan["waypoints"]]}
    return out


def _readable_object(o: dict[str, Any]) -> dict[str, Any]:
    p, d = o["position"], o["dimensions"]
    out: dict[str, Any] = {
        "object_id": o["objectId"], "class": o["classification"],
        "confidence": o["confidence"] / CONFIDENCE,
        "offset_m": [p["xOffset"] / MM, p["yOffset"] / MM], "z_m": p["z"] / MM,
        "size_m": [d["length"] / MM, d["width"] / MM, d["height"] / MM],
        "yaw_rad": o["yaw"] / ANGLE,
    }
    if (v := o.get("velocity")) is not None:
        out["velocity_mps"] = [v["vx"] / MM, v["vy"] / MM]
    if (t := o.get("trackId")) is not None:
        out["track"] = {t[0]: t[1]}
    if "objectLabel" in o:
        out["label"] = o["objectLabel"]
    if (flags := o.get("flags")) is not None:
        out["flags"] = [_FLAG_NAMES[v] if k == "known" else v for k, v in flags]
    return out
