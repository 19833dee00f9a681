"""bench/heads_latency.py splits a scene's time into parse, views and answers without counting
any part twice (a fake clock: no timings are asserted)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _script() -> ModuleType:
    path = ROOT / "bench" / "heads_latency.py"
    spec = importlib.util.spec_from_file_location("heads_latency", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["heads_latency"] = module
    spec.loader.exec_module(module)
    return module


def test_the_first_askers_answers_are_not_short_by_the_parse(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Parse 5 ms, each new view 2 ms, each answer 1 ms: both askers' answers take 9 ms, the
    first asker's views 5 + 4 ms (the parse counts as its evidence), the scene 5 + 2 · 13 ms."""
    hl = _script()
    clock = [0.0]

    def spend(ms: float) -> None:
        clock[0] += ms / 1e3

    def fake_chain(questions: dict[int, str], view_for: Any, cfg: Any) -> None:
        for q in questions.values():
            view_for(q)
            spend(1.0)

    def fake_view(*args: Any, **kwargs: Any) -> object:
        spend(2.0)
        return object()

    monkeypatch.setattr(hl.time, "perf_counter", lambda: clock[0])
    monkeypatch.setattr(hl.time, "thread_time", lambda: clock[0])
    monkeypatch.setattr(hl, "parse_scene", lambda raw: spend(5.0))
    monkeypatch.setattr(hl, "build_method_view", fake_view)
    monkeypatch.setattr(hl, "answer_chain", fake_chain)
    plan = "my planned future trajectory [" + ",".join(f"({k}.0,0.0)" for k in range(1, 7)) + "]"
    asker = {1: f"I am CAV_EGO at (0.0,0.0). {plan}?", 2: "I am CAV_EGO at (0.0,0.0). Q2?"}
    asker |= {n: asker[1] for n in range(3, 10)}  # two views: with the plan, and without
    t = hl._time_scene({}, {"1": dict(asker), "ego": dict(asker)}, None, "gmark")
    assert t["parse"] == pytest.approx([5.0, 5.0])
    assert t["heads"] == pytest.approx([9.0] * 4)
    assert t["kg"] == pytest.approx([9.0, 9.0, 4.0, 4.0])
    assert t["scene"] == pytest.approx([31.0, 31.0])
