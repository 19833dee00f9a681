"""Seeded random scenes for tests and benchmarks: plain geometry, no traffic model.

Objects are dropped on a five-lane road ahead of and behind the ego; every agent detects each
object with probability ``p_detect`` with Gaussian position noise, and sometimes reports a false
positive. For plausible traffic, CAV sensors with occlusion and calibrated detection noise use
the simulator (:mod:`gmark_rdf.sim`); this module only needs to be fast and reproducible.
"""

from __future__ import annotations

import random
from typing import Any


def random_scene(
    seed: int,
    n_agents: int = 2,
    n_objects: int = 15,
    *,
    p_detect: float = 0.7,
    noise_m: float = 0.3,
    span_m: tuple[float, float] = (-20.0, 80.0),
) -> dict[str, Any]:
    """A scene JSON dict (coordinates "ego") with ``n_agents`` CAVs and ``n_objects`` objects."""
    rng = random.Random(seed)
    lanes = [-7.0, -3.5, 0.0, 3.5, 7.0]
    objects = [
        (
            rng.uniform(*span_m),
            rng.choice(lanes) + rng.gauss(0, 0.3),
            rng.choice(["car", "car", "car", "truck", "pedestrian"]),
        )
        for _ in range(n_objects)
    ]
    agents = []
    for a in range(n_agents):
        ax, ay = (
            (0.0, 0.0)
            if a == 0
            else (rng.uniform(span_m[0] - 10, span_m[1] - 20), rng.choice([-3.5, 3.5]))
        )
        observations = []
        for k, (x, y, cls) in enumerate(objects):
            if rng.random() < p_detect:
                observations.append(
                    {
                        "obs_id": f"a{a}/{k}",
                        "class": cls,
                        "x_m": x + rng.gauss(0, noise_m),
                        "y_m": y + rng.gauss(0, noise_m),
                        "confidence": round(rng.uniform(0.2, 1.0), 3),
                    }
                )
        if rng.random() < 0.5:
            observations.append(
                {
                    "obs_id": f"a{a}/fp",
                    "class": "car",
                    "x_m": rng.uniform(0, 60),
                    "y_m": rng.uniform(-8, 8),
                    "confidence": 0.25,
                }
            )
        traj = [[ax + 5.0 * (k + 1), ay + 0.2 * k * rng.uniform(-1, 1)] for k in range(6)]
        agents.append(
            {
                "agent_id": f"cav{a}" if a else "ego",
                "role": "ego" if a == 0 else "partner",
                "pose": {"x_m": ax, "y_m": ay, "yaw_rad": 0.0},
                "velocity_mps": [10.0, 0.0],
                "planned_trajectory": traj,
                "trajectory_dt_s": 0.5,
                "observations": observations,
            }
        )
    return {
        "version": 1,
        "scene_id": f"rand-{seed}",
        "timestamp_s": 10.0,
        "coordinates": "ego",
        "agents": agents,
    }
