"""Shared fixtures: hand-made scenes and a seeded random scene maker for property tests."""

from __future__ import annotations

import copy
import json
import random
from pathlib import Path
from typing import Any

import pytest

DATA = Path(__file__).parent / "data"


def load_example() -> dict[str, Any]:
    return json.loads((DATA / "scene_doc_example.json").read_text())


def obs(obs_id: str, x: float, y: float, conf: float = 0.9, cls: str = "car", **kw: Any
        ) -> dict[str, Any]:
    return {"obs_id": obs_id, "class": cls, "x_m": x, "y_m": y, "confidence": conf, **kw}


def agent(agent_id: str, role: str = "partner", x: float = 0.0, y: float = 0.0, yaw: float = 0.0,
          observations: list[dict[str, Any]] | None = None, **kw: Any) -> dict[str, Any]:
    return {"agent_id": agent_id, "role": role, "pose": {"x_m": x, "y_m": y, "yaw_rad": yaw},
            "observations": observations or [], **kw}


def scene(agents: list[dict[str, Any]], scene_id: str = "t-1", **kw: Any) -> dict[str, Any]:
    return {"version": 1, "scene_id": scene_id, "timestamp_s": 10.0, "coordinates": "ego",
            "agents": agents, **kw}


def random_scene(seed: int, n_agents: int = 2, n_objects: int = 15) -> dict[str, Any]:
    """A random cooperative scene in ego coordinates: objects on a road, noisy detections."""
    rng = random.Random(seed)
    objects = [(rng.uniform(-20, 80), rng.choice([-7.0, -3.5, 0.0, 3.5, 7.0]) + rng.gauss(0, 0.3),
                rng.choice(["car", "car", "car", "truck", "pedestrian"])) for _ in range(n_objects)]
    agents = []
    for a in range(n_agents):
        ax, ay = (0.0, 0.0) if a == 0 else (rng.uniform(-30, 60), rng.choice([-3.5, 3.5]))
        observations = []
        for k, (x, y, cls) in enumerate(objects):
            if rng.random() < 0.7:
                observations.append(obs(f"a{a}/{k}", x + rng.gauss(0, 0.3), y + rng.gauss(0, 0.3),
                                        round(rng.uniform(0.2, 1.0), 3), cls))
        if rng.random() < 0.5:
            observations.append(obs(f"a{a}/fp", rng.uniform(0, 60), rng.uniform(-8, 8), 0.25))
        traj = [[ax + 5.0 * (k + 1), ay + 0.2 * k * rng.uniform(-1, 1)] for k in range(6)]
        agents.append(agent(f"cav{a}" if a else "ego", "ego" if a == 0 else "partner", ax, ay,
                            0.0, observations, planned_trajectory=traj, velocity_mps=[10.0, 0.0]))
    return scene(agents, scene_id=f"rand-{seed}")


@pytest.fixture
def example() -> dict[str, Any]:
    return copy.deepcopy(load_example())
