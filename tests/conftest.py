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


__all__ = ["agent", "load_example", "moving_scene", "obs", "random_scene", "scene"]


def moving_scene(seed: int, n_frames: int = 5, grid_m: float = 0.0) -> dict[str, Any]:
    """``random_scene(seed, ...)`` with ``n_frames`` history frames (0.1 s apart, oldest first):
    every object moves along x at a speed of its own, each detection is dropped now and then,
    most carry a track id of their agent's tracker and a few trade it with another; positions
    on a ``grid_m`` grid when > 0 (equal distances: the tie orders of the linker)."""
    import random

    rng = random.Random(seed)
    now = random_scene(seed, 1 + seed % 3, 6 + (5 * seed) % 25, p_detect=0.8, span_m=(-30, 60))
    speed = {k: rng.choice([0.0, 3.0, 10.0, 15.0]) for k in range(64)}
    tracked = {(a["agent_id"], o["obs_id"]) for a in now["agents"] for o in a["observations"]
               if rng.random() < 0.7}

    def frame(t: float) -> dict[str, Any]:
        f = copy.deepcopy({"timestamp_s": t, "agents": now["agents"]})
        for a in f["agents"]:
            kept = []
            for o in a["observations"]:
                if t < 10.0 and rng.random() < 0.15:
                    continue
                k = int(o["obs_id"].split("/")[1]) if o["obs_id"][-1].isdigit() else 63
                o["x_m"] -= speed[k % 64] * (10.0 - t)
                if grid_m > 0:
                    o["x_m"], o["y_m"] = (round(v / grid_m) * grid_m for v in (o["x_m"], o["y_m"]))
                if (a["agent_id"], o["obs_id"]) in tracked:
                    swap = t < 10.0 and rng.random() < 0.05
                    o["track_id"] = f"t{rng.randrange(40) if swap else o['obs_id']}"
                kept.append(o)
            a["observations"] = kept
        return f

    out = frame(10.0)
    out.update(version=1, scene_id=now["scene_id"], coordinates="ego")
    out["history"] = [frame(10.0 - 0.1 * k) for k in range(n_frames, 0, -1)]
    return out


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


@pytest.fixture(scope="session")
def trained_models(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with ``gmark-corrected.json``: the gmark method's learned heads trained on a
    tiny simulated bench (as tests/heads/learned/test_training.py makes one; ~20 s)."""
    from gmark_rdf.cli.main import main

    root = tmp_path_factory.mktemp("models-corrected")
    kit, bench, out = root / "kit", root / "bench", root / "models"
    assert main(["sim", "--scenes", "4", "--frames", "50", "--seed", "3", "--val-fraction", "0",
                 "--out", str(kit)]) == 0
    assert main(["bench", "make", "--kit", str(kit / "train.jsonl.gz"), "--profile", "realistic",
                 "--seed", "0", "--history", "3", "--out", str(bench)]) == 0
    assert main(["train", "--bench", str(bench), "--method", "gmark", "--semantics", "corrected",
                 "--val-every", "2", "--out", str(out)]) == 0
    return out
