"""The heads use the KG's trust by default (``HeadsConfig.trust``): a car only a partner reports,
in space the ego observes as free, is left out of the Q1–Q4 rule answers on both engines and in
``gmark answer``; switched off (``trust=False``, ``--no-trust``) it is kept. Every answer says
which applied."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from gmark_rdf.cli.main import main
from gmark_rdf.heads.answers import answer_stored, answer_tasks, heads_config
from gmark_rdf.heads.chain import HeadsConfig
from gmark_rdf.pipeline import build_scene_graph
from gmark_rdf.rdf.store import OxigraphStore
from tests.conftest import agent, obs, scene

GHOST = (-12.0, 3.0)
TRUSTED = (-40.0, 1.0)  # beyond the ego's 27 m where its silence says anything: never flagged


@pytest.fixture
def ghost_scene() -> dict[str, Any]:
    """CAV_1 drives toward the ego and reports a car 12 m from it, in the ego's clear view, that
    the ego does not detect: a ghost in the ego's free space (and an honest far one)."""
    return scene(
        [
            agent("ego", "ego", planned_trajectory=[[5, 0], [10, 0]]),
            agent("cav1", x=-30.0, y=0.0, planned_trajectory=[[-25, 0], [-20, 0], [-15, 0],
                  [-10, 0], [-5, 0], [0, 0]],
                  observations=[obs("c1", *GHOST), obs("c2", *TRUSTED)]),
        ],
        scene_id="ghosted",
    )


def _points(answers: list[Any]) -> set[tuple[float, float]]:
    return {(o.x_m, o.y_m) for a in answers for o in a.objects}


def test_the_default_heads_leave_a_flagged_ghost_out_of_q1_to_q4(ghost_scene):
    sg = build_scene_graph(ghost_scene)
    flagged = sg.kg.hypotheses.xy[sg.kg.conflicts_ego_free_space].tolist()
    assert flagged == [list(GHOST)]
    store = OxigraphStore()
    store.put_scene("ghosted", sg.text)
    tasks = ("q1", "q2", "q3", "q4")
    assert HeadsConfig().trust
    for cfg in (HeadsConfig(), heads_config("official", "rules")):
        memory = answer_tasks(sg.kg, "cav1", tasks, cfg)
        sparql = answer_stored(store, "ghosted", "cav1", tasks, cfg)
        assert memory == sparql
        assert GHOST not in _points(memory) and TRUSTED in _points(memory)
        assert all(a.to_dict()["trust"] is True for a in memory)
        off = replace(cfg, trust=False)
        memory = answer_tasks(sg.kg, "cav1", tasks, off)
        assert memory == answer_stored(store, "ghosted", "cav1", tasks, off)
        assert {GHOST, TRUSTED} <= _points(memory)
        assert all(a.to_dict()["trust"] is False for a in memory)


def test_gmark_answer_uses_trust_unless_no_trust(ghost_scene, tmp_path: Path, capsys):
    path = tmp_path / "ghosted.json"
    path.write_text(json.dumps(ghost_scene))
    for engine in ("sparql", "memory"):
        seen = {}
        for flag in ([], ["--no-trust"]):
            argv = ["answer", str(path), "--task", "q4", "--asker", "cav1", "--heads", "rules",
                    "--engine", engine, *flag]
            assert main(argv) == 0
            out = json.loads(capsys.readouterr().out)
            seen[bool(flag)] = out
            points = {(o["x_m"], o["y_m"]) for o in out["objects"]}
            assert (GHOST in points) is bool(flag)
            assert out["trust"] is not bool(flag)
        assert seen[False]["answer"] != seen[True]["answer"]


def test_learned_heads_without_trust_get_the_trust_columns_masked():
    """``trust=False`` masks the trust ψ columns to their training medians, as an ablation
    does; with trust they are the KG's own values."""
    from gmark_rdf.heads.chain import _masked
    from gmark_rdf.kg.features import TRUST

    cfg = HeadsConfig(masked=frozenset({"support"}))
    assert _masked(cfg) == {"support"}
    assert _masked(replace(cfg, trust=False)) == {"support", *TRUST}


def test_the_learned_heads_leave_a_flagged_ghost_out_unless_trust_is_off(ghost_scene):
    """The shipped models keep the ghost (fitted on clean scenes, they never learned what the
    flag means): with trust their Q1–Q4 answers leave it out, without trust they keep it."""
    sg = build_scene_graph(ghost_scene)
    tasks = ("q1", "q2", "q3", "q4")
    for semantics in ("official", "corrected"):
        cfg = heads_config(semantics, "learned")
        with_trust = answer_tasks(sg.kg, "cav1", tasks, cfg)
        assert GHOST not in _points(with_trust) and TRUSTED in _points(with_trust)
        assert all(a.heads == "learned" and a.trust for a in with_trust)
        without = answer_tasks(sg.kg, "cav1", tasks, replace(cfg, trust=False))
        assert GHOST in _points(without)
