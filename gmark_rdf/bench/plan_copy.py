"""``plan-copy``: answer NQ8 and NQ9 by copying the plan the asker states, and nothing else.

    answer_plan_copy(questions, yaw_rad) -> {node: (question asked, answer)}   one dialogue
    run_plan_copy(bench_dir) -> MethodRun                                      a bench folder

What the row measures: in V2V-GoT-QA the NQ9 reference is the asker's own future trajectory
(``future_trajectory_str_in_ego``, BENCHMARK.md §4) — the same six waypoints its questions state
as "my planned future trajectory" — and the NQ8 reference is the official speed/steering class of
that future in the asker's own frame. A system that repeats the stated plan therefore scores
what the row shows without looking at a single object; a learned or rule head is only worth
something on these nodes where it beats this row.

The rule:

* **NQ8**: the plan the NQ8 question states (its context phrase ``… if my planned future
  trajectory is TE6?``, which every NQ8 carries), from the asker location of the question
  prefix, classified by the official classifier in the asker's own frame
  (``heads.control.compute_speed_steering_of_plan``; the heading is the asker's pose in the
  scene, as the NQ8 head reads it). No gap keeping, no obstacle.
* **NQ9**: that plan, six waypoints. The NQ9 question itself states no plan (its context is the
  NQ8 phrase and answer), so the plan is the one the asker stated earlier in the same dialogue
  (the NQ8 question; failing that, the first question of the dialogue that states one). A
  dialogue that states no plan at all is answered with the asker's plan as the scene shares it
  (first six waypoints), like the NQ9 head.
* Every other node is not answered: those records are left out of the evaluation, so the row's
  other columns are empty ("–").

Contexts are rebuilt from this answerer's own predictions, as ``gmark bench run`` does
(``qa.chain.chain_context``): NQ8's parent NQ7 is not answered, so its context carries the plan
phrase with an empty answer part.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path

import numpy as np

from gmark_rdf.bench.evaluate import answers_from_outputs, evaluate
from gmark_rdf.bench.records import QARecord
from gmark_rdf.bench.run import ASKER_AGENT, MethodRun
from gmark_rdf.bench.train_data import iter_groups
from gmark_rdf.heads import control
from gmark_rdf.qa import text as T
from gmark_rdf.qa.chain import PARENTS, chain_context
from gmark_rdf.scene.model import FloatArray

METHOD = "plan-copy"
NODES = (8, 9)
#: where a dialogue states the asker's plan, in the order plan-copy looks (NQ8 first)
_PLAN_NODES = (8, 1, 3, 4, 5, 7)


def stated_plan(questions: Mapping[int, str]) -> FloatArray | None:
    """(6, 2) the asker's plan as its dialogue states it (NQ8's question first), if it does."""
    for node in _PLAN_NODES:
        if node in questions:
            plan = control.parse_asker_plan(questions[node])
            if plan is not None:
                return plan
    return None


def answer_plan_copy(
    questions: Mapping[int, str],
    yaw_rad: float,
    scene_plan: FloatArray | None = None,
) -> dict[int, tuple[str, str]]:
    """NQ8 and NQ9 of one (frame, asker) dialogue ({node: question text}) by the rule above:
    {node: (question asked, answer)}. ``yaw_rad``: the asker's heading in the ego frame;
    ``scene_plan``: (K, 2) its shared plan, used only when no question states one."""
    plan = stated_plan(questions)
    if plan is None and scene_plan is not None and len(scene_plan) >= 6:
        plan = np.asarray(scene_plan, np.float64)[:6]
    preds: dict[int, str] = {}
    asked: dict[int, tuple[str, str]] = {}
    for node in (n for n in NODES if n in questions):
        q = chain_context(
            node,
            questions[node],
            [preds.get(p, "") for p in PARENTS[node]],
            plan_text=control.find_plan_text(questions[node]) or "",
        )
        if plan is None:
            out = T.answer_nq8(4, 2) if node == 8 else T.answer_nq9(np.zeros((6, 2)).tolist())
        elif node == 8:
            loc = control.parse_asker_location(q)
            start = np.zeros(2) if loc is None else np.asarray(loc, np.float64)
            out = T.answer_nq8(*control.compute_speed_steering_of_plan(start, plan, yaw_rad))
        else:
            out = T.answer_nq9(plan.tolist())
        preds[node] = out
        asked[node] = (q, out)
    return asked


def run_plan_copy(bench_dir: str | Path) -> MethodRun:
    """Answer every NQ8 / NQ9 question of ``bench_dir`` by plan copy and score them with the
    benchmark's evaluator (the other nodes' questions are not part of the run)."""
    start = time.perf_counter()
    done: dict[tuple[int, int], tuple[QARecord, str]] = {}
    order: list[QARecord] = []
    for g in iter_groups(bench_dir):
        if not any(n in g.records for n in NODES):
            continue
        asker = g.scene.current.agent(ASKER_AGENT[g.key[2]])
        asked = answer_plan_copy(
            {n: r.question for n, r in g.records.items()},
            asker.pose.yaw_rad,
            asker.planned_trajectory,
        )
        for node, (q, out) in asked.items():
            rec = g.records[node]
            done[rec.key] = (replace(rec, question=q), out)
            order.append(rec)
    wall = time.perf_counter() - start
    order.sort(key=lambda r: r.key)
    outputs = tuple(done[r.key][1] for r in order)
    return MethodRun(
        method=METHOD,
        heads="none",
        records=tuple(done[r.key][0] for r in order),
        outputs=outputs,
        report=evaluate(order, answers_from_outputs(order, list(outputs))),
        wall_s=wall,
    )
