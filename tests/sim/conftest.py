import json

import pytest

from gmark_rdf.sim.config import SimConfig
from gmark_rdf.sim.kit import simulate_scene_records


@pytest.fixture(scope="session")
def small_scene_records():
    """One simulated scene, 45 frames (seed 5, intersection-capable default config)."""
    return [json.loads(line) for line in simulate_scene_records((SimConfig(), 5, "train", 0, 45, 2, 0))]
