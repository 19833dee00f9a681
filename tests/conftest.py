"""Shared fixtures: hand-made scene builders; ``random_scene`` for property tests."""

from __future__ import annotations

import copy
import json
import os
from pathlib import Path
from typing import Any

import pytest

from gmark_rdf.scene.random import random_scene

DATA = Path(__file__).parent / "data"

# In-process app tests build scenes inline: a worker pool per TestClient app would add ~1.5 s
# each. The pool has its own tests (tests/service/test_operations.py) and the servers started
# as subprocesses run with the default (tests/service/test_reliability.py drops this).
os.environ.setdefault("GMARK_INGEST_PROCESSES", "0")


__all__ = ["agent", "load_example", "obs", "random_scene", "scene"]


def load_example() -> dict[str, Any]:
    return json.loads((DATA / "scene_doc_example.json").read_text())


def obs(
    obs_id: str, x: float, y: float, conf: float = 0.9, cls: str = "car", **kw: Any
) -> dict[str, Any]:
    return {"obs_id": obs_id, "class": cls, "x_m": x, "y_m": y, "confidence": conf, **kw}


def agent(
    agent_id: str,
    role: str = "partner",
    x: float = 0.0,
    y: float = 0.0,
    yaw: float = 0.0,
    observations: list[dict[str, Any]] | None = None,
    **kw: Any,
) -> dict[str, Any]:
    return {
        "agent_id": agent_id,
        "role": role,
        "pose": {"x_m": x, "y_m": y, "yaw_rad": yaw},
        "observations": observations or [],
        **kw,
    }


def scene(agents: list[dict[str, Any]], scene_id: str = "t-1", **kw: Any) -> dict[str, Any]:
    return {
        "version": 1,
        "scene_id": scene_id,
        "timestamp_s": 10.0,
        "coordinates": "ego",
        "agents": agents,
        **kw,
    }


@pytest.fixture
def example() -> dict[str, Any]:
    return copy.deepcopy(load_example())
