"""Per-stage latency of the KG method on a bench folder's own scenes, all stages in one pass.

    measure_bench_latency(bench_dir, cfg, *, max_scenes=200, seed=0) -> LatencyReport

Per scene (one frame of the bench: its scene JSON and both askers' nine questions), in order:

* ``parse``: ``parse_scene`` of the scene JSON (validation, latency compensation);
* ``evidence``, ``association``, ``temporal``, ``enrichment``: the KG stages as
  ``kg.pipeline.build_kg_timed`` times them;
* ``heads_q1_q4`` / ``heads_q5_q9``: each asker's dialogue answered by the graph-of-thoughts
  chain (``heads.chain.answer_chain``, the heads of ``cfg``: learned or rules) over that KG,
  summed over the askers; Q1–Q4 includes building the asker's object table;
* ``rdf_text``: writing the scene graph's N-Triples (``rdf.materialize.to_text``);
  ``store_load``: putting it into an in-memory Oxigraph store; ``sparql_q1_q4``: the Q1–Q4 SPARQL
  heads over the stored graph (``heads.retrieval.answer_all_from_store``) for each asker.

Simplifications, stated: one KG per scene, from the scene as its vehicles report it (what the
service builds); ``gmark bench run`` builds one per asker and question state instead (the
question's asker location and plan replace the reported ones), at the same cost per KG. The
chain is timed around its calls of ``view_for``, which it makes once per node right before
answering it: the time from the start to the NQ5 call is table + Q1–Q4, the rest Q5–Q9.

Medians and 90th percentiles are over scenes (wall time, ``time.perf_counter``, one core, after
a warm-up pass over the first scenes); the load average (``os.getloadavg``) before and after the
pass says how busy the machine was. More than ``max_scenes`` scenes: a seeded sample of them.
"""

from __future__ import annotations

import os
import random
import statistics
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from gmark_rdf.bench.run import ASKER_AGENT, load_manifest
from gmark_rdf.bench.train_data import Group, iter_groups
from gmark_rdf.heads.chain import HeadsConfig, answer_chain
from gmark_rdf.heads.objects import MethodView, table_from_kg
from gmark_rdf.heads.retrieval import TASKS, answer_all_from_store
from gmark_rdf.kg import build_kg_timed
from gmark_rdf.rdf.materialize import to_text
from gmark_rdf.rdf.store import OxigraphStore
from gmark_rdf.scene import parse_scene

#: (key, what the figure calls it), in pipeline order
STAGES: tuple[tuple[str, str], ...] = (
    ("parse", "parse"),
    ("evidence", "local evidence"),
    ("association", "association"),
    ("temporal", "temporal links"),
    ("enrichment", "enrichment"),
    ("heads_q1_q4", "Q1–Q4 heads"),
    ("heads_q5_q9", "Q5–Q9 heads"),
    ("rdf_text", "RDF materialisation"),
    ("store_load", "store load"),
    ("sparql_q1_q4", "SPARQL Q1–Q4"),
)
RDF_STAGES = frozenset({"rdf_text", "store_load", "sparql_q1_q4"})
WARM_UP_SCENES = 3
FIRST_TIMED_NODE = 5  # the Q5–Q9 part starts at this node's view_for call


@dataclass(frozen=True, slots=True, kw_only=True)
class LatencyReport:
    """Per stage, median and p90 ms per scene (``stages``: key -> (median, p90)); ``total`` is
    per scene the sum of every stage."""

    n_scenes: int
    n_scenes_in_bench: int
    n_dialogues: int
    stages: Mapping[str, tuple[float, float]]
    total: tuple[float, float]
    load_before: tuple[float, float, float]
    load_after: tuple[float, float, float]
    cpu_count: int
    heads: str

    def to_dict(self) -> dict[str, object]:
        def ms(v: tuple[float, float]) -> dict[str, float]:
            return {"median_ms": round(v[0], 4), "p90_ms": round(v[1], 4)}

        return {
            "n_scenes": self.n_scenes,
            "n_scenes_in_bench": self.n_scenes_in_bench,
            "n_dialogues": self.n_dialogues,
            "heads": self.heads,
            "stages": {k: ms(self.stages[k]) for k, _ in STAGES},
            "total": ms(self.total),
            "load_average_before": list(self.load_before),
            "load_average_after": list(self.load_after),
            "cpu_count": self.cpu_count,
        }


def _time_dialogue(group: Group, view: MethodView, cfg: HeadsConfig) -> tuple[float, float]:
    """(ms of table + Q1–Q4, ms of Q5–Q9) of one asker's chain over ``view``."""
    marks: list[float] = []
    questions = {n: r.question for n, r in group.records.items()}

    def view_for(_: str) -> MethodView:
        marks.append(time.perf_counter())
        return view

    t0 = time.perf_counter()
    answer_chain(questions, view_for, cfg)
    t1 = time.perf_counter()
    if len(marks) != len(questions):
        raise RuntimeError("answer_chain no longer asks for one view per node; fix the timing")
    nodes = sorted(questions)
    cut = marks[nodes.index(FIRST_TIMED_NODE)] if FIRST_TIMED_NODE in nodes else t1
    return (cut - t0) * 1e3, (t1 - cut) * 1e3


def _measure_scene(
    groups: Sequence[Group], cfg: HeadsConfig, store: OxigraphStore
) -> dict[str, float]:
    raw = groups[0].raw
    t0 = time.perf_counter()
    scene = parse_scene(raw)
    t1 = time.perf_counter()
    kg, st = build_kg_timed(scene)
    row = {
        "parse": (t1 - t0) * 1e3,
        "evidence": st.evidence_ms,
        "association": st.association_ms,
        "temporal": st.temporal_ms,
        "enrichment": st.enrichment_ms,
        "heads_q1_q4": 0.0,
        "heads_q5_q9": 0.0,
    }
    askers = [ASKER_AGENT[g.key[2]] for g in groups]
    for g, asker in zip(groups, askers, strict=True):
        t = time.perf_counter()
        view = MethodView(table=table_from_kg(kg, asker), kg=kg)
        table_ms = (time.perf_counter() - t) * 1e3
        a, b = _time_dialogue(g, view, cfg)
        row["heads_q1_q4"] += table_ms + a
        row["heads_q5_q9"] += b
    t2 = time.perf_counter()
    text = to_text(kg)
    t3 = time.perf_counter()
    store.put_scene(scene.scene_id, text)
    t4 = time.perf_counter()
    for asker in askers:
        answer_all_from_store(store, scene.scene_id, asker, TASKS, cfg.retrieval,
                              trust=cfg.trust)
    t5 = time.perf_counter()
    row |= {"rdf_text": (t3 - t2) * 1e3, "store_load": (t4 - t3) * 1e3,
            "sparql_q1_q4": (t5 - t4) * 1e3}
    return row


def _frames(bench_dir: Path, max_scenes: int, seed: int) -> tuple[set[tuple[int, int]], int]:
    scenes = load_manifest(bench_dir)["scenes"]
    keys = sorted((s["scenario_index"], s["local_timestamp_index"]) for s in scenes)
    if len(keys) > max_scenes:
        keys = sorted(random.Random(seed).sample(keys, max_scenes))
    return set(keys), len(scenes)


def _p90(vals: Sequence[float]) -> float:
    return sorted(vals)[int(0.9 * (len(vals) - 1))]


def measure_bench_latency(
    bench_dir: str | Path, cfg: HeadsConfig, *, max_scenes: int = 200, seed: int = 0
) -> LatencyReport:
    """Per-stage latency of the KG method over (a seeded sample of at most ``max_scenes`` of)
    the bench's scenes; ``cfg``: the heads to time (see the module docstring)."""
    if max_scenes < 1:
        raise ValueError("max_scenes must be >= 1")
    bench = Path(bench_dir)
    chosen, n_in_bench = _frames(bench, max_scenes, seed)
    by_frame: dict[tuple[int, int], list[Group]] = {}
    for g in iter_groups(bench):
        if g.key[:2] in chosen:
            by_frame.setdefault(g.key[:2], []).append(g)
    frames = [by_frame[k] for k in sorted(by_frame)]
    for groups in frames[:WARM_UP_SCENES]:  # imports, query caches, first-call costs
        _measure_scene(groups, cfg, OxigraphStore())
    store = OxigraphStore()
    load_before = os.getloadavg()
    rows = [_measure_scene(groups, cfg, store) for groups in frames]
    load_after = os.getloadavg()
    totals = [sum(r.values()) for r in rows]
    return LatencyReport(
        n_scenes=len(rows),
        n_scenes_in_bench=n_in_bench,
        n_dialogues=sum(len(g) for g in frames),
        stages={
            k: (statistics.median(r[k] for r in rows), _p90([r[k] for r in rows]))
            for k, _ in STAGES
        },
        total=(statistics.median(totals), _p90(totals)),
        load_before=load_before,
        load_after=load_after,
        cpu_count=os.cpu_count() or 1,
        heads=cfg.heads,
    )
