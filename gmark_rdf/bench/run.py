"""Benchmark runner: answer every question of a ``bench make`` folder with one method, score it.

    run_benchmark(bench_dir, method, cfg=None) -> MethodRun
    answer_frame(raw_scene, records_by_node, method, cfg, parsed=None) -> {node: output text}

Graph of thoughts at test time (``heads.chain.answer_chain``): the nine nodes of one (frame,
asker) are answered in order, and each question's context is rebuilt from *this method's
predicted* parent answers (``qa.chain``; NQ2→3, {1,3}→4, 4→5, 4→6, {5,6}→7, 7→8, 8→9). A head
reads only the rebuilt question text and the scene — never the reference fields of the record
(answer, distance_to_waypoint, future_time, suggested_*, dist, angle, qa_sub_type, the future
strings, …). The NQ8 context phrase states the asker's plan; it is taken from the question's
own text, not from ``future_trajectory_str_in_ego`` (which equals the NQ9 reference).

Heads: the learned ones (``gmark train`` models, ``heads.learned``) or the rules, under
``official`` answer semantics by default (``bench_config``), using the KG's trust unless
``HeadsConfig.trust`` is off (``--no-trust``; ``MethodRun.trust`` and the results say which).
The method (``bench.baselines``) only decides what evidence the heads see; each method has its
own fitted models.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from gmark_rdf.bench.baselines import ABLATIONS, METHODS, RawScene, build_method_view
from gmark_rdf.bench.evaluate import Report, answers_from_outputs, evaluate
from gmark_rdf.bench.kit import describe_kit_inputs
from gmark_rdf.bench.records import QARecord, load_questions
from gmark_rdf.errors import InputError, SceneError
from gmark_rdf.heads import control
from gmark_rdf.heads.chain import HeadsConfig, answer_chain
from gmark_rdf.heads.learned.model_file import default_model_path, load_models
from gmark_rdf.heads.objects import MethodView
from gmark_rdf.heads.retrieval import RetrievalConfig
from gmark_rdf.scene import parse_scene
from gmark_rdf.scene.model import Scene

ASKER_AGENT: Mapping[str, str] = {"ego": "ego", "1": "cav1"}
OFFICIAL = "official"


def bench_config(**changes: Any) -> HeadsConfig:
    """The heads' configuration of benchmark runs: ``official`` answer semantics."""
    return HeadsConfig(**{"retrieval": RetrievalConfig(semantics=OFFICIAL), **changes})


@dataclass(frozen=True, slots=True, kw_only=True)
class MethodRun:
    method: str
    heads: str  # "learned", "rules", or "none" (an answerer without heads: plan-copy)
    records: tuple[QARecord, ...]  # the questions as asked (contexts from predictions)
    outputs: tuple[str, ...]
    report: Report
    wall_s: float
    ablation: str | None = None
    trust: bool | None = None  # the heads used the KG's trust (None: no heads)


# --- one (frame, asker) ----------------------------------------------------------------------


def answer_frame(
    raw: RawScene,
    records: Mapping[int, QARecord],
    method: str,
    cfg: HeadsConfig,
    parsed: Scene | None = None,
) -> dict[int, tuple[QARecord, str]]:
    """Answer the nodes of one (frame, asker) in chain order: {node: (question asked, output)};
    each question's evidence is the method's view (a ``BUILDERS`` key) with the asker location
    and plan it states; ``parsed``: ``parse_scene(raw)``, whose shared work every view reuses
    (``build_method_view``)."""
    asker = ASKER_AGENT[next(iter(records.values())).asker_cav_id]
    views: dict[tuple[object, ...], MethodView] = {}

    def view_for(question: str) -> MethodView:
        loc = control.parse_asker_location(question)
        # the plan the question itself states (bodies of NQ1/3/4/5/7, NQ8's phrase)
        plan = control.parse_asker_plan(question)
        key = (loc, None if plan is None else plan.round(2).tobytes())
        if key not in views:
            views[key] = build_method_view(
                raw, method, asker_id=asker, asker_xy=loc, asker_plan=plan, parsed=parsed
            )
        return views[key]

    asked = answer_chain({n: r.question for n, r in records.items()}, view_for, cfg)
    return {n: (replace(records[n], question=q), out) for n, (q, out) in asked.items()}


# --- a whole benchmark folder ---------------------------------------------------------------


def load_manifest(bench_dir: Path) -> dict[str, Any]:
    path = bench_dir / "manifest.json"
    if not path.exists():
        raise InputError(f"{path} not found; build the folder with `gmark bench make` first")
    try:
        manifest: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    except ValueError as exc:
        raise InputError(f"{path} is not JSON ({exc}); rebuild it with `gmark bench make`") from exc
    if not isinstance(manifest, dict) or not isinstance(manifest.get("scenes"), list):
        raise InputError(f"{path} is not a bench manifest (no \"scenes\" list); "
                         "rebuild it with `gmark bench make`")
    questions = manifest.get("questions")
    if not isinstance(questions, str) or not (bench_dir / questions).is_file():
        raise InputError(f"{path} names the questions file {questions!r}, which is not in "
                         f"{bench_dir}; rebuild the folder with `gmark bench make`")
    return manifest


def read_bench_scene(path: Path) -> dict[str, Any]:
    """A bench folder's scene JSON; InputError naming the file when it is missing or not JSON."""
    try:
        raw: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputError(f"cannot read the bench scene {path}: {exc.strerror}; "
                         "rebuild the folder with `gmark bench make`") from exc
    except (ValueError, RecursionError) as exc:  # RecursionError: nested too deeply
        raise InputError(f"the bench scene {path} is not JSON ({exc}); "
                         "rebuild the folder with `gmark bench make`") from exc
    return raw


def parse_bench_scene(path: Path, raw: Any) -> Scene:
    """``parse_scene(raw)`` of the bench scene ``path``; its SceneError names the file."""
    try:
        return parse_scene(raw)
    except SceneError as exc:
        raise SceneError(
            f"the bench scene {path}: {exc}; rebuild the folder with `gmark bench make`",
            exc.problems,
        ) from exc


def run_benchmark(
    bench_dir: str | Path,
    method: str,
    cfg: HeadsConfig | None = None,
    *,
    questions: Sequence[QARecord] | None = None,
    ablation: str | None = None,
) -> MethodRun:
    """Answer and score every question of ``bench_dir`` (``questions`` overrides its file).

    ``ablation`` (a key of ``ABLATIONS``, method ``gmark`` only): the KG method with its heads
    fixed — the gmark models, answered from the ablated evidence and features."""
    if method not in METHODS:
        raise InputError(f"unknown method {method!r}; use one of {', '.join(METHODS)}")
    cfg = cfg or bench_config()
    if cfg.heads == "learned" and cfg.models is None:
        cfg = replace(cfg, models=load_models(default_model_path(method, cfg.retrieval.semantics)))
    view_method = method
    if ablation is not None:
        if ablation not in ABLATIONS or method != "gmark":
            raise InputError(
                f"ablation {ablation!r} is not one of the KG method's: {', '.join(ABLATIONS)}"
            )
        view_method = ABLATIONS[ablation].view
        cfg = replace(cfg, masked=ABLATIONS[ablation].masked)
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
    scene: tuple[str, RawScene, Scene] | None = None  # the frame both askers' groups share
    for (scen, local, _), by_node in sorted(groups.items()):
        name = files.get((scen, local))
        if name is None:
            raise InputError(f"no scene file for scenario {scen} frame {local} in the manifest")
        if scene is None or scene[0] != name:
            raw = read_bench_scene(bench / name)
            scene = (name, raw, parse_bench_scene(bench / name, raw))
        for node, (q, out) in answer_frame(scene[1], by_node, view_method, cfg, scene[2]).items():
            done[(node, by_node[node].id)] = (q, out)
    wall = time.perf_counter() - start
    asked = tuple(done[r.key][0] for r in qs)
    outputs = tuple(done[r.key][1] for r in qs)
    report = evaluate(qs, answers_from_outputs(qs, list(outputs)))
    return MethodRun(
        method=method,
        heads=cfg.heads,
        records=asked,
        outputs=outputs,
        report=report,
        wall_s=wall,
        ablation=ablation,
        trust=cfg.trust,
    )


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
    "with the kit's GT boxes). Published rows run on the real V2V4Real test split; each of our "
    "rows names what it ran on (a simulated kit, or a sample of real frames, with simulated "
    "detections), so the rows are not a like-for-like comparison."
)


def compute_table_values(
    report: Report, columns: Sequence[tuple[str, int, str]] = COLUMNS
) -> tuple[float | None, ...]:
    """The report's value of each column (None where the report lacks the node or field)."""
    d = report.to_dict()
    out: list[float | None] = []
    for _, node, key in columns:
        m = d.get(f"nq{node}", {})
        if key == "f1_mean":
            f1 = [m[k] for k in ("f1@0.5", "f1@1", "f1@2", "f1@4") if k in m]
            out.append(float(np.mean(f1)) if f1 else None)
        else:
            out.append(m.get(key))
    return tuple(out)


METHOD_TITLES: Mapping[str, str] = {
    "gmark": "gmark-rdf (KG)",
    "ego-only": "ego-only (no cooperation)",
    "late-fusion": "late fusion (flat fused list)",
    "flat": "flat (every detection)",
    "plan-copy": "plan copy (NQ8/NQ9: the plan the question states)",
}


def run_label(
    method: str,
    manifest: Mapping[str, Any],
    retrieval: RetrievalConfig | None = None,
    heads: str = "rules",
    trust: bool | None = True,
) -> str:
    """A row's label: the method, the bench's inputs, and the heads and answer semantics it ran
    with (none for an answerer without heads, ``heads="none"``), "without trust" when the heads
    did not use the KG's trust (``HeadsConfig.trust``)."""
    base = (
        f"{METHOD_TITLES[method]} — {describe_kit_inputs(manifest)}, {manifest['rules']} rules, "
        f"seed {manifest['seed']}"
    )
    if heads == "none":
        return base
    rc = retrieval or RetrievalConfig(semantics=OFFICIAL)
    return (
        f"{base}, {'learned' if heads == 'learned' else 'rule'} heads, "
        f"{rc.semantics} answer semantics{'' if trust is not False else ', without trust'}"
    )


def format_cell(v: float | None, col: str) -> str:
    if v is None:
        return "–"
    return f"{100 * v:.2f}%" if col.startswith("NQ9 CR") else f"{v:.3f}"


def format_results_markdown(
    rows: Sequence[tuple[str, tuple[float | None, ...]]],
    columns: Sequence[tuple[str, int, str]] = COLUMNS,
    *,
    published: bool = True,
) -> str:
    """A Markdown table of ``rows`` (label, values of ``columns``), then the published rows and
    their note (``published``: only for the default columns, the ones the papers print)."""
    head = "| inputs | " + " | ".join(c for c, _, _ in columns) + " |"
    sep = "|---|" + "---|" * len(columns)
    lines = [head, sep]
    for label, vals in (*rows, *(PUBLISHED if published else ())):
        cells = " | ".join(format_cell(v, c) for v, (c, _, _) in zip(vals, columns, strict=True))
        lines.append(f"| {label} | {cells} |")
    table = "\n".join(lines) + "\n"
    return table + "\n" + PUBLISHED_FIELDS_NOTE + "\n" if published else table


def describe_model_files(files: Mapping[tuple[str, str], Path]) -> list[dict[str, str]]:
    """The model files that answer, as ``bench run``'s results.json and ``gmark report``'s
    report.json name them: method, semantics, path and sha256, sorted."""
    return [{"method": m, "semantics": s, "path": str(p),
             "sha256": hashlib.sha256(p.read_bytes()).hexdigest()}
            for (m, s), p in sorted(files.items())]


def results_json(
    runs: Sequence[MethodRun],
    manifest: Mapping[str, Any],
    retrieval: RetrievalConfig | None = None,
    model_files: Sequence[Mapping[str, str]] = (),
) -> dict[str, Any]:
    """``bench run``'s results.json; ``model_files``: :func:`describe_model_files` of the files
    that answered (none for the rule heads)."""
    return {
        "bench": {k: manifest[k] for k in ("kit", "profile", "rules", "seed", "history_frames")},
        "model_files": [dict(f) for f in model_files],
        "columns": [{"column": c, "node": n, "field": k} for c, n, k in COLUMNS],
        "runs": [
            {
                "method": r.method,
                "label": run_label(r.method, manifest, retrieval, r.heads, r.trust),
                "heads": r.heads,
                "trust": r.trust,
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
