"""The published JSON Schema of scene JSON version 1 (SCENE_FORMAT.md).

The schema is the single statement of the shape of a scene; :mod:`gmark_rdf.scene.parse`
validates against it and then checks what JSON Schema cannot say (unique ids, exactly one
ego, positions within 1 km of the ego, strictly older history, finite numbers).
"""

from __future__ import annotations

import copy
from typing import Any, Final

# the object classes a detection may name (numpy-free here, so `gmark schema` starts fast)
CLASSES: Final[tuple[str, ...]] = (
    "car",
    "truck",
    "bus",
    "motorcycle",
    "bicycle",
    "pedestrian",
    "unknown",
)
SCHEMA_ID: Final = "https://w3id.org/gmark/schema/scene-v1.json"
MAX_OBSERVATIONS: Final = 10_000
MAX_RANGE_FROM_EGO_M: Final = 1000.0
# no vehicle is near it: a larger speed is a unit or encoding error (and 1e308 m/s overflows
# the 3 s futures the heads print)
MAX_SPEED_MPS: Final = 1000.0
SCENE_ID_PATTERN: Final = r"^[A-Za-z0-9._:/-]{1,128}$"

# JSON allows integers of any size; beyond a double's range they cannot be used as numbers here
_MAX_NUMBER: Final = 1.7976931348623157e308
_NUMBER: Final = {"type": "number", "minimum": -_MAX_NUMBER, "maximum": _MAX_NUMBER}
_VEC2: Final = {"type": "array", "items": _NUMBER, "minItems": 2, "maxItems": 2}
_ID: Final = {"type": "string", "minLength": 1, "maxLength": 256}

_OBSERVATION: Final = {
    "type": "object",
    "description": "One detection: position in metres, in the agent's or the ego frame "
    "depending on `coordinates`.",
    "required": ["obs_id", "class", "x_m", "y_m", "confidence"],
    "additionalProperties": False,
    "properties": {
        "obs_id": {**_ID, "description": "Unique within the scene."},
        "class": {"enum": list(CLASSES)},
        "x_m": _NUMBER,
        "y_m": _NUMBER,
        "z_m": _NUMBER,
        "length_m": {"type": "number", "minimum": 0, "maximum": _MAX_NUMBER},
        "width_m": {"type": "number", "minimum": 0, "maximum": _MAX_NUMBER},
        "height_m": {"type": "number", "minimum": 0, "maximum": _MAX_NUMBER},
        "yaw_rad": _NUMBER,
        "confidence": {"type": "number", "minimum": 0, "maximum": 1},
        "velocity_mps": _VEC2,
        "track_id": _ID,
        "flags": {"type": "array", "items": {"type": "string", "maxLength": 256}},
    },
}

_AGENT: Final = {
    "type": "object",
    "required": ["agent_id", "role", "pose", "observations"],
    "additionalProperties": False,
    "properties": {
        "agent_id": {**_ID, "description": "Unique within the scene."},
        "role": {"enum": ["ego", "partner"]},
        "pose": {
            "type": "object",
            "description": "The agent's pose in the ego frame (ego_T_agent).",
            "required": ["x_m", "y_m", "yaw_rad"],
            "additionalProperties": False,
            "properties": {"x_m": _NUMBER, "y_m": _NUMBER, "yaw_rad": _NUMBER},
        },
        "timestamp_s": _NUMBER,
        "velocity_mps": _VEC2,
        "sensor_range_m": {"type": "number", "exclusiveMinimum": 0, "maximum": _MAX_NUMBER},
        "planned_trajectory": {"type": "array", "items": _VEC2, "maxItems": 1000},
        "trajectory_dt_s": {"type": "number", "exclusiveMinimum": 0, "maximum": _MAX_NUMBER},
        "observations": {"type": "array", "items": _OBSERVATION},
    },
}

_FRAME_PROPERTIES: Final = {
    "version": {"const": 1},
    "scene_id": {"type": "string", "pattern": SCENE_ID_PATTERN},
    "timestamp_s": _NUMBER,
    "coordinates": {"enum": ["ego", "agent"]},
    "agents": {"type": "array", "items": _AGENT, "minItems": 1},
}

_HISTORY_FRAME: Final = {
    "type": "object",
    "description": "An earlier frame, same shape as a scene without its own history; "
    'positions in the current ego frame (coordinates "ego") or mapped into it by the poses.',
    "required": ["timestamp_s", "agents"],
    "additionalProperties": False,
    "properties": _FRAME_PROPERTIES,
}

SCENE_SCHEMA: Final[dict[str, Any]] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": SCHEMA_ID,
    "title": "gmark-rdf scene, version 1",
    "description": "One timestamp seen by N >= 1 connected vehicles (SCENE_FORMAT.md).",
    "type": "object",
    "required": ["version", "scene_id", "timestamp_s", "coordinates", "agents"],
    "additionalProperties": False,
    "properties": {
        **_FRAME_PROPERTIES,
        "history": {"type": "array", "items": _HISTORY_FRAME},
    },
}


def scene_json_schema() -> dict[str, Any]:
    """A copy of the published schema (safe to modify)."""
    return copy.deepcopy(SCENE_SCHEMA)
