"""Test scenes for the service: ``tests/data/scene_doc_example.json`` copied and extended."""

from __future__ import annotations

import copy
import json
import random
from pathlib import Path
from typing import Any

EXAMPLE = Path(__file__).resolve().parents[1] / "data" / "scene_doc_example.json"


def example_scene() -> dict[str, Any]:
    return json.loads(EXAMPLE.read_text(encoding="utf-8"))


def make_scene(scene_id: str, objects: int = 4, seed: int = 0) -> dict[str, Any]:
    """Two CAVs (ego at the origin, a partner behind it) seeing ``objects`` cars ahead; every
    third car is seen by only one of them, the rest by both (cooperative hypotheses)."""
    rng = random.Random(seed)
    raw = example_scene()
    raw["scene_id"] = scene_id
    ego, partner = raw["agents"]
    partner["pose"] = {"x_m": -15.0, "y_m": 3.5, "yaw_rad": 0.0}
    partner["sensor_range_m"] = 100.0
    partner["planned_trajectory"] = [[-10.0, 3.5], [-5.0, 3.5], [0.0, 3.4], [5.0, 3.2]]
    partner["trajectory_dt_s"] = 0.5
    ego["observations"], partner["observations"] = [], []
    for k in range(objects):
        x, y = 8.0 + 9.0 * k, rng.uniform(-6.0, 6.0)
        base = copy.deepcopy({"class": "car", "length_m": 4.5, "width_m": 1.9})
        if k % 3 != 2:
            ego["observations"].append({**base, "obs_id": f"ego/{k}", "x_m": x, "y_m": y,
                                        "confidence": round(rng.uniform(0.5, 0.95), 3)})
        if k % 3 != 0:
            partner["observations"].append({
                **base, "obs_id": f"cav1/{k}", "x_m": x + rng.uniform(-0.3, 0.3),
                "y_m": y + rng.uniform(-0.3, 0.3), "confidence": round(rng.uniform(0.5, 0.95), 3)})
    return raw
