import json
import math

import pytest

from gmark_rdf.scene.parse import check_scene_json
from gmark_rdf.sim.config import SimConfig
from gmark_rdf.sim.kit import simulate_scene_records


@pytest.fixture(scope="session")
def small_scene_records():
    """One simulated scene, 45 frames (seed 5, intersection-capable default config)."""
    return [
        json.loads(line)
        for line in simulate_scene_records((SimConfig(), 5, "train", 0, 45, 2, 0, None))
    ]


ALLOWED = {"car", "truck", "bus", "motorcycle", "bicycle", "pedestrian", "unknown"}


def _numbers(x):
    if isinstance(x, dict):
        for v in x.values():
            yield from _numbers(v)
    elif isinstance(x, list):
        for v in x:
            yield from _numbers(v)
    elif isinstance(x, float | int) and not isinstance(x, bool):
        yield x


def _assert_valid_scene(scene):
    """Contract checks of a scene JSON: schema, unique ids, finite numbers, classes, 1 km."""
    assert check_scene_json(scene) == []
    assert {"version", "scene_id", "timestamp_s", "coordinates", "agents"} <= set(scene)
    obs_ids = [o["obs_id"] for a in scene["agents"] for o in a["observations"]]
    assert len(obs_ids) == len(set(obs_ids))
    assert len({a["agent_id"] for a in scene["agents"]}) == len(scene["agents"])
    assert all(math.isfinite(v) for v in _numbers(scene))
    for a in scene["agents"]:
        for o in a["observations"]:
            assert o["class"] in ALLOWED and 0 <= o["confidence"] <= 1
            assert math.hypot(o["x_m"], o["y_m"]) < 1000.0


@pytest.fixture(scope="session")
def assert_valid_scene():
    return _assert_valid_scene
