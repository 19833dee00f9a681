"""Scene contract: the typed input model, its JSON Schema, and parsing at the boundary.

The names below are imported from their modules on first use, so that what needs only the
schema (``gmark schema``) does not load numpy and the parsers (start-up: gmark_rdf/cli/main.py).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from gmark_rdf.scene.model import Agent, Frame, Observation, Pose2D, Scene
    from gmark_rdf.scene.parse import check_scene_json, parse_scene, parse_scene_text
    from gmark_rdf.scene.schema import CLASSES, scene_json_schema

_EXPORTS = {
    "CLASSES": "schema",
    "Agent": "model",
    "Frame": "model",
    "Observation": "model",
    "Pose2D": "model",
    "Scene": "model",
    "check_scene_json": "parse",
    "parse_scene": "parse",
    "parse_scene_text": "parse",
    "scene_json_schema": "schema",
}

__all__ = [
    "CLASSES",
    "Agent",
    "Frame",
    "Observation",
    "Pose2D",
    "Scene",
    "check_scene_json",
    "parse_scene",
    "parse_scene_text",
    "scene_json_schema",
]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value  # the next lookup is a plain attribute
    return value
