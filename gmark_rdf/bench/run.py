"""Benchmark runner: answer every question of a ``bench make`` folder with one method, score it.

    run_benchmark(bench_dir, method, cfg=None) -> MethodRun
    answer_frame(raw_scene, records_by_node, method, cfg) -> {node: output text}

Graph of thoughts at test time: the nine nodes of one (frame, asker) are answered in order, and
each question's context is rebuilt from *this method's predicted* parent answers
(``generate.chain_context``; NQ2→3, {1,3}→4, 4→5, 4→6, {5,6}→7, 7→8, 8→9). A head reads only the
rebuilt question text and the scene — never the reference fields of the record (answer,
distance_to_waypoint, future_time, suggested_*, dist, angle, qa_sub_type, the future strings,
…). The NQ8 context phrase states the asker's plan; it is taken from the question's own text,
not from ``future_trajectory_str_in_ego`` (which equals the NQ9 reference).

Heads per node: Q1–Q4 the label rules on each method's object table (``heads.retrieval``
``select_rows``, the KG's hypotheses for KG methods), under ``RunConfig.retrieval.semantics``
(``official`` by default); a reported object at another CAV's shared location takes that
location (as the benchmark names a CAV by its pose);
NQ5/NQ7 ``heads.motion``; NQ6 ``heads.notability``; NQ8 ``heads.control``; NQ9
``heads.trajectory``. The method (``bench.baselines``) only decides what evidence the heads see.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from gmark_rdf.bench.baselines import METHODS, MethodView, RawScene, build_method_view
from gmark_rdf.bench.evaluate import Report, answers_from_outputs, evaluate
from gmark_rdf.bench.generate import chain_context
from gmark_rdf.bench.kit import describe_kit_inputs
from gmark_rdf.bench.records import QARecord, load_questions
from gmark_rdf.errors import InputError
from gmark_rdf.heads import control, motion, notability, trajectory
from gmark_rdf.heads.motion import MotionConfig
from gmark_rdf.heads.notability import NotabilityConfig
from gmark_rdf.heads.retrieval import RetrievalConfig, answer_points, select_rows
from gmark_rdf.heads.trajectory import GapConfig
from gmark_rdf.qa import text as T

PARENTS: Mapping[int, tuple[int, ...]] = {
    1: (),
    2: (),
    3: (2,),
    4: (1, 3),
    5: (4,),
    6: (4,),
    7: (5, 6),
    8: (7,),
    9: (8,),
}
ASKER_AGENT: Mapping[str, str] = {"ego": "ego", "1": "cav1"}
OFFICIAL = "official"
_RETRIEVAL_FORMAT: Mapping[str, Callable[[Sequence[Sequence[float]]], str]] = {
    "q1": T.answer_nq1,
    "q2": T.answer_nq2,
    "q3": T.answer_nq3,
    "q4": T.answer_nq4,
}


@dataclass(frozen=True, slots=True, kw_only=True)
class RunConfig:
    """Configuration of every head (alternatives live here, not in extra heads)."""

    retrieval: RetrievalConfig = field(default_factory=lambda: RetrievalConfig(semantics=OFFICIAL))
    motion: MotionConfig = field(default_factory=MotionConfig)
    gap: GapConfig = field(default_factory=GapConfig)

    @property
    def notability(self) -> NotabilityConfig:
        return NotabilityConfig(retrieval=self.retrieval)


@dataclass(frozen=True, slots=True, kw_only=True)
class MethodRun:
    method: str
    records: tuple[QARecord, ...]  # the questions as asked (contexts from predictions)
    outputs: tuple[str, ...]
    report: Report
    wall_s: float


# --- one question ---------------------------------------------------------------------------


def _retrieval(node: int, view: MethodView, cfg: RunConfig) -> str:
    task = f"q{node}"
    rows = select_rows(view.table, (task,), cfg.retrieval)[task]
    return _RETRIEVAL_FORMAT[task]([xy for xy, _ in answer_points(view.table, rows, cfg.retrieval)])


def answer_node(record: QARecord, view: MethodView, cfg: RunConfig) -> str:
    """The output text of one (context-rebuilt) question."""
    node, q, table = record.node, record.question, view.table
    if node <= 4:
        return _retrieval(node, view, cfg)
    if node == 5:
        return motion.answer_nq5(table, q, cfg.motion)
    if node == 6:
        return notability.answer_nq6(table, q, cfg.notability)
    if node == 7:
        return motion.answer_nq7(table, q, cfg.motion)
    if node == 8:
        return control.answer_nq8(table, q, cfg.gap)
    return trajectory.answer_nq9(table, cfg.gap, cfg.motion)


def _with_question_plan(record: QARecord) -> QARecord:
    """NQ8's context phrase names the asker's plan: take it from the question text itself."""
    if record.node != 8:
        return record
    return replace(
        record, future_trajectory_str_in_ego=control.find_plan_text(record.question) or ""
    )


def answer_frame(
    raw: RawScene, records: Mapping[int, QARecord], method: str, cfg: RunConfig
) -> dict[int, tuple[QARecord, str]]:
    """Answer the nodes of one (frame, asker) in chain order: {node: (question asked, output)}."""
    preds: dict[int, str] = {}
    asked: dict[int, tuple[QARecord, str]] = {}
    views: dict[tuple[object, ...], MethodView] = {}
    for node in sorted(records):
        rec = records[node]
        parents = [preds.get(p, "") for p in PARENTS[node]]
        q = chain_context(_with_question_plan(rec), parents) if PARENTS[node] else rec
        loc = control.parse_asker_location(q.question)
        # the plan the question itself states (bodies of NQ1/3/4/5/7, NQ8's phrase)
        plan = control.parse_asker_plan(q.question)
        key = (loc, None if plan is None else plan.round(2).tobytes())
        if key not in views:
            views[key] = build_method_view(
                raw, method, asker_id=ASKER_AGENT[rec.asker_cav_id], asker_xy=loc, asker_plan=plan
            )
        out = answer_node(q, views[key], cfg)
        preds[node] = out
        asked[node] = (q, out)
    return asked


# --- a whole benchmark folder ---------------------------------------------------------------


def load_manifest(bench_dir: Path) -> dict[str, Any]:
    path = bench_dir / "manifest.json"
    if not path.exists():
        raise InputError(f"{path} not found; build the folder with `gmark bench make` first")
    manifest: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    return manifest


def run_benchmark(
    bench_dir: str | Path,
    method: str,
    cfg: RunConfig | None = None,
    *,
    questions: Sequence[QARecord] | None = None,
) -> MethodRun:
    """Answer and score every question of ``bench_dir`` (``questions`` overrides its file)."""
    if method not in METHODS:
        raise InputError(f"unknown method {method!r}; use one of {', '.join(METHODS)}")
    cfg = cfg or RunConfig()
    bench = Path(bench_dir)
    manifest = load_manifest(bench)
    qs = list(questions) if questions is not None else load_questions(bench / manifest["questions"])
    files = {
        (s["scenario_index"], s["local_timestamp_index"]): s["file"] for s in manifest["scenes"]
    }
    groups: dict[tuple[int, int, str], dict[int, QARecord]] = {}
    for r in qs:
        groups.setdefault((r.scenario_index, r.local_timestamp_index, r.asker_cav_id), {})[
            r.node
        ] = r
    start = time.perf_counter()
    done: dict[tuple[int, int], tuple[QARecord, str]] = {}
    for (scen, local, _), by_node in sorted(groups.items()):
        name = files.get((scen, local))
        if name is None:
            raise InputError(f"no scene file for scenario {scen} frame {local} in the manifest")
        raw = json.loads((bench / name).read_text(encoding="utf-8"))
        for node, (q, out) in answer_frame(raw, by_node, method, cfg).items():
            done[(node, by_node[node].id)] = (q, out)
    wall = time.perf_counter() - start
    asked = tuple(done[r.key][0] for r in qs)
    outputs = tuple(done[r.key][1] for r in qs)
    report = evaluate(qs, answers_from_outputs(qs, list(outputs)))
    return MethodRun(method=method, records=asked, outputs=outputs, report=report, wall_s=wall)


# --- results table --------------------------------------------------------------------------

#: (column, node, our metric field) — what each column of the results table reads.
COLUMNS: tuple[tuple[str, int, str], ...] = (
    ("NQ1 F1", 1, "f1_mean"),
    ("NQ2 F1", 2, "f1_mean"),
    ("NQ3 F1", 3, "f1_mean"),
    ("NQ4 F1", 4, "f1_mean"),
    ("NQ5 L2 (m)", 5, "l2_mean"),
    ("NQ6 acc", 6, "accuracy"),
    ("NQ7 L2 (m)", 7, "l2_mean"),
    ("NQ8 Action L1", 8, "action_l1"),
    ("NQ9 L2 avg (m)", 9, "l2_avg"),
    ("NQ9 CR avg", 9, "collision_rate"),
)

#: BENCHMARK.md §6, as published; None where the paper gives no number for the column.
PUBLISHED: tuple[tuple[str, tuple[float | None, ...]], ...] = (
    (
        "V2V-GoT paper — real V2V4Real test, learned (LLM, graph of thoughts)",
        (0.525, 0.301, 0.440, 0.608, 8.05, 0.874, 7.61, 0.088, 2.62, 0.0183),
    ),
    (
        "G-MARK paper — real V2V4Real test, graph built on GT boxes + GT visibility lists",
        (0.586, 0.428, 0.494, 0.614, 3.822, 0.905, 3.822, 0.076, 2.71, None),
    ),
    ("V2V-LLM paper — real V2V4Real test, learned (LLM)", (None,) * 8 + (4.93, None)),
    ("No Fusion (V2V-LLM paper) — real V2V4Real test, learned", (None,) * 8 + (5.84, None)),
    ("CoBEVT (V2V-LLM paper) — real V2V4Real test, learned", (None,) * 8 + (5.42, None)),
)

PUBLISHED_FIELDS_NOTE = (
    "Published rows: NQ1–NQ4 'F1' as the papers print it (the distance threshold is not stated "
    "in BENCHMARK.md §6; our column is the mean of f1@0.5/1/2/4); NQ5/NQ7 'L2' as printed "
    "(V2V-GoT: field not stated; G-MARK's figure is a third of the first-waypoint error; ours is "
    "`l2_mean` = mean of the 0 s location and 3 s waypoint errors over matched pairs); NQ8 "
    "'Action L1' = mean(|Δspeed| + |Δsteer|) / 8 (`action_l1`); NQ9 L2 average of 1/2/3 s "
    "(`l2_avg`); CR = collision rate averaged over 1/2/3 s (`collision_rate`; ours: BEV overlap "
    "with simulated GT boxes). Published rows run on real V2V4Real data; ours on simulated "
    "kits, so the rows are not a like-for-like comparison."
)


def compute_table_values(report: Report) -> tuple[float | None, ...]:
    d = report.to_dict()
    out: list[float | None] = []
    for _, node, key in COLUMNS:
        m = d.get(f"nq{node}", {})
        if key == "f1_mean":
            f1 = [m[k] for k in ("f1@0.5", "f1@1", "f1@2", "f1@4") if k in m]
            out.append(float(np.mean(f1)) if f1 else None)
        else:
            out.append(m.get(key))
    return tuple(out)


def run_label(
    method: str, manifest: Mapping[str, Any], retrieval: RetrievalConfig | None = None
) -> str:
    name = {
        "gmark": "gmark-rdf (KG)",
        "ego-only": "ego-only (no cooperation)",
        "late-fusion": "late fusion (flat fused list)",
        "flat": "flat (every detection)",
    }[method]
    rc = retrieval or RetrievalConfig(semantics=OFFICIAL)
    vis = f", {rc.semantics} answer semantics"
    return (
        f"{name} — {describe_kit_inputs(manifest)}, {manifest['rules']} rules, "
        f"seed {manifest['seed']}, deterministic heads{vis}"
    )


def _cell(v: float | None, col: str) -> str:
    if v is None:
        return "–"
    return f"{100 * v:.2f}%" if col.startswith("NQ9 CR") else f"{v:.3f}"


def format_results_markdown(rows: Sequence[tuple[str, tuple[float | None, ...]]]) -> str:
    head = "| inputs | " + " | ".join(c for c, _, _ in COLUMNS) + " |"
    sep = "|---|" + "---|" * len(COLUMNS)
    lines = [head, sep]
    for label, vals in (*rows, *PUBLISHED):
        cells = " | ".join(_cell(v, c) for v, (c, _, _) in zip(vals, COLUMNS, strict=True))
        lines.append(f"| {label} | {cells} |")
    return "\n".join(lines) + "\n\n" + PUBLISHED_FIELDS_NOTE + "\n"


def results_json(
    runs: Sequence[MethodRun], manifest: Mapping[str, Any], retrieval: RetrievalConfig | None = None
) -> dict[str, Any]:
    return {
        "bench": {k: manifest[k] for k in ("kit", "profile", "rules", "seed", "history_frames")},
        "columns": [{"column": c, "node": n, "field": k} for c, n, k in COLUMNS],
        "runs": [
            {
                "method": r.method,
                "label": run_label(r.method, manifest, retrieval),
                "wall_s": round(r.wall_s, 2),
                "table": dict(
                    zip([c for c, _, _ in COLUMNS], compute_table_values(r.report), strict=True)
                ),
                "report": r.report.to_dict(),
            }
            for r in runs
        ],
        "published": [
            {"label": label, "table": dict(zip([c for c, _, _ in COLUMNS], vals, strict=True))}
            for label, vals in PUBLISHED
        ],
        "published_fields_note": PUBLISHED_FIELDS_NOTE,
    }
