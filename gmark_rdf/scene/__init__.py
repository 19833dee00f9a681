"""Scene contract: the typed input model, its JSON Schema, and parsing at the boundary."""

from gmark_rdf.scene.model import CLASSES, Agent, Frame, Observation, Pose2D, Scene
from gmark_rdf.scene.parse import check_scene_json, parse_scene, parse_scene_text
from gmark_rdf.scene.schema import scene_json_schema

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
