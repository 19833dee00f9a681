"""The report's files: ``report.md``, ``report.json`` and PNG figures, from a ``ReportData``.

    write_report(data, out_dir) -> [paths written]

Figures (``bench.figures``), per bench folder ``bK`` and answer semantics ``S``:

* ``bK-S-methods-scores.png`` / ``bK-S-methods-l2.png``: every method and plan-copy side by side,
  per node, for the F1 / accuracy fields (higher is better, 0–1) and the L2 fields (metres,
  lower is better);
* ``bK-S-ablations-scores.png`` / ``bK-S-ablations-l2.png``: the KG method and each of its
  ablations, the same fields;
* ``bK-latency.png``: median ms per scene of each stage (``bench.latency``).

NQ8 Action L1 and the NQ9 collision rate are in the tables only (lower is better, on a 0–1
scale that would share no axis with the others).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from gmark_rdf.bench.baselines import ABLATIONS
from gmark_rdf.bench.latency import RDF_STAGES, STAGES
from gmark_rdf.bench.report import (
    BYTES_PER_SAMPLE_NOTE,
    EXTRA_COLUMNS,
    BenchPart,
    ReportData,
    ReportRow,
)
from gmark_rdf.bench.run import COLUMNS, format_results_markdown

Columns = Sequence[tuple[str, int, str]]
SCORE_BARS: tuple[tuple[str, int, str], ...] = (
    ("NQ1 F1", 1, "f1_mean"),
    ("NQ2 F1", 2, "f1_mean"),
    ("NQ3 F1", 3, "f1_mean"),
    ("NQ4 F1", 4, "f1_mean"),
    ("NQ4 exist. F1", 4, "existence_f1"),
    ("NQ5 F1@2", 5, "f1@2"),
    ("NQ5 action acc", 5, "action_accuracy"),
    ("NQ6 acc", 6, "accuracy"),
    ("NQ7 F1@2", 7, "f1@2"),
    ("NQ7 action acc", 7, "action_accuracy"),
    ("NQ8 acc", 8, "accuracy"),
)
L2_BARS: tuple[tuple[str, int, str], ...] = (
    ("NQ5 L2", 5, "l2_mean"),
    ("NQ7 L2", 7, "l2_mean"),
    ("NQ9 L2 1 s", 9, "l2_1s"),
    ("NQ9 L2 2 s", 9, "l2_2s"),
    ("NQ9 L2 3 s", 9, "l2_3s"),
    ("NQ9 L2 avg", 9, "l2_avg"),
)
L2_PANELS = (2, 4)  # NQ5/NQ7 (object motion) beside NQ9 (the asker's plan), each to its scale
L2_NOTE = "NQ5/NQ7: mean of the 0 s and 3 s errors over matched objects; NQ9 on its own scale."
F1_NOTE = "F1 of NQ1–NQ4: mean of f1@0.5/1/2/4 m; F1@2: at 2 m. A missing bar (–): not answered."
PLAN_COPY_NOTE = (
    "Plan copy answers NQ8 with the official speed/steering classes of the plan the question "
    "states and NQ9 with that plan (`gmark_rdf/bench/plan_copy.py`), scored by the same "
    "evaluator; it answers no other node (–). The NQ9 reference is the asker's own future, which "
    "is the plan its questions state, so a head earns credit on NQ8/NQ9 only where it beats "
    "this row."
)


def _series(rows: Sequence[ReportRow], columns: Columns, name_of: dict[str, str] | None = None
            ) -> list[tuple[str, Sequence[float | None]]]:
    names = name_of or {}
    return [(names.get(r.run.ablation or r.run.method, r.run.ablation or r.run.method),
             r.values(columns)) for r in rows]


def _figures(data: ReportData, out: Path) -> list[tuple[str, str, Path]]:
    """(section, caption, path) of every figure written."""
    from gmark_rdf.bench.figures import save_grouped_bars, save_stage_bars

    made: list[tuple[str, str, Path]] = []
    for part in data.benches:
        for sem in data.spec.semantics:
            heads = _heads_name(data.spec.heads)
            where = f"{part.tag}: {part.inputs}, {sem} answer semantics, {heads}"
            for kind, rows, names in (
                ("methods", data.method_rows(part.tag, sem), None),
                ("ablations", data.ablation_rows(part.tag, sem), {"gmark": "gmark (no ablation)"}),
            ):
                if kind == "ablations" and len(rows) < 2:
                    continue
                for fields, cols, ylabel, panels in (
                    ("scores", SCORE_BARS, "F1 / accuracy", None),
                    ("l2", L2_BARS, "L2 error (m), lower is better", L2_PANELS),
                ):
                    path = out / f"{part.tag}-{sem}-{kind}-{fields}.png"
                    save_grouped_bars(path, title=f"{kind.capitalize()} — {where}",
                                      groups=[c for c, _, _ in cols],
                                      series=_series(rows, cols, names), ylabel=ylabel,
                                      note=F1_NOTE if fields == "scores" else L2_NOTE,
                                      panels=panels)
                    made.append((f"{part.tag}-{sem}-{kind}", f"{kind}, {fields}", path))
        if part.latency is not None:
            lat = part.latency
            kinds = ["rdf" if k in RDF_STAGES else "heads" if k.startswith("heads") else "kg"
                     for k, _ in STAGES]
            path = out / f"{part.tag}-latency.png"
            save_stage_bars(path, title=f"Per-stage latency — {part.tag}: {part.inputs}, "
                            f"{_heads_name(lat.heads)}", stages=[(name, *lat.stages[k])
                                                          for k, name in STAGES],
                            kinds=kinds, note=_load_text(part))
            made.append((f"{part.tag}-latency", "per-stage latency", path))
    return made


def _heads_name(kind: str) -> str:
    return "learned heads" if kind == "learned" else "rule heads"


def _load_text(part: BenchPart) -> str:
    lat = part.latency
    if lat is None:
        return ""
    b, a = lat.load_before, lat.load_after
    return (f"{lat.n_scenes} of {lat.n_scenes_in_bench} scenes, {lat.n_dialogues} dialogues; "
            f"load average {b[0]:.2f} {b[1]:.2f} {b[2]:.2f} before, {a[0]:.2f} {a[1]:.2f} "
            f"{a[2]:.2f} after, {lat.cpu_count} CPUs")


def _table(rows: Sequence[ReportRow], columns: Columns = COLUMNS, *, published: bool = False,
           short: bool = False) -> str:
    """Rows by their labels (``short``: the KG method's ablations, named by the ablation)."""
    def label(r: ReportRow) -> str:
        if not short:
            return r.label
        return f"ablation `{r.run.ablation}`" if r.run.ablation else "gmark-rdf (KG), no ablation"

    return format_results_markdown([(label(r), r.values(columns)) for r in rows], columns,
                                   published=published)


def _bench_table(data: ReportData) -> str:
    lines = ["| bench | folder | inputs | kit evidence | rules | detection seed | scenes | "
             "questions | frames skipped |", "|---|---|---|---|---|---|---|---|---|"]
    for b in data.benches:
        m, c = b.manifest, b.manifest.get("counts", {})
        lines.append(f"| {b.tag} | `{b.path}` | {b.inputs} | {m['kit']['source']['evidence']} | "
                     f"{m['rules']} | {m['seed']} | {len(m['scenes'])} | "
                     f"{c.get('questions', '?')} | {c.get('frames_skipped', '?')} |")
    return "\n".join(lines) + "\n"


def _heads_text(data: ReportData) -> str:
    spec = data.spec
    if spec.heads == "rules":
        masked = ", ".join(f"`{n}`" for n in spec.ablations if ABLATIONS[n].view == "gmark")
        return ("Heads: the rule heads (`gmark_rdf/heads/`), no model files."
                + (f" With rule heads the ablations that only hide ψ features ({masked}) change "
                   "nothing: the rules read no ψ features, only the evidence the view builds."
                   if masked else "") + "\n")
    files = "\n".join(f"* {m}, {s}: `{p}`" for (m, s), p in sorted(spec.model_files.items()))
    return f"Heads: learned (`gmark train`), one model file per method and semantics:\n\n{files}\n"


def _latency_section(part: BenchPart) -> str:
    lat = part.latency
    if lat is None:
        return f"## Per-stage latency — {part.tag}\n\nNot measured (`--latency-scenes 0`).\n"
    lines = ["| stage | median ms per scene | p90 ms |", "|---|---|---|"]
    lines += [f"| {name} | {lat.stages[k][0]:.3f} | {lat.stages[k][1]:.3f} |" for k, name in STAGES]
    lines.append(f"| **all stages** (per scene sum) | {lat.total[0]:.3f} | {lat.total[1]:.3f} |")
    how = (
        f"The KG method with {_heads_name(lat.heads)} ({part.latency_semantics} answer "
        "semantics), one process, wall time, all stages measured in one pass over the bench's "
        f"own scenes (`gmark_rdf/bench/latency.py`): {_load_text(part)}. A scene is one frame, "
        "answered for both askers (Q1–Q4 includes their object tables); the RDF path writes "
        "the scene's N-Triples, loads them into an in-memory Oxigraph store and runs the Q1–Q4 "
        "SPARQL heads for both askers. Times depend on the machine and its load; compare stages "
        "within one report."
    )
    return (f"## Per-stage latency — {part.tag}\n\n" + "\n".join(lines) + f"\n\n{how}\n\n"
            f"![per-stage latency]({part.tag}-latency.png)\n")


def format_report_markdown(data: ReportData, figures: Sequence[tuple[str, str, Path]]) -> str:
    def images(section: str) -> str:
        return "".join(f"![{cap}]({p.name})\n\n" for s, cap, p in figures if s == section)

    main = [r for r in data.rows if r.kind in ("method", "plan-copy")]
    out = [
        "# V2V-GoT-QA report\n",
        "Written by `gmark report`; every number below (and more: every metric field of every "
        "node) is in `report.json`. Rows are labelled by their inputs: real V2V4Real frames or a "
        "simulated kit, oracle or realistic detections, official or corrected rules and answer "
        "semantics, learned or rule heads.\n",
        "## Benches\n", _bench_table(data), _heads_text(data),
        "## Main table\n", _table(main, published=True), PLAN_COPY_NOTE + "\n",
        "## More fields\n",
        "Fields the papers do not print (so no published rows).\n",
        _table(main, EXTRA_COLUMNS),
    ]
    for part in data.benches:
        for sem in data.spec.semantics:
            out += [f"## Methods side by side — {part.tag}, {sem} answer semantics\n",
                    images(f"{part.tag}-{sem}-methods")]
            abl = data.ablation_rows(part.tag, sem)
            if len(abl) > 1:
                what = "\n".join(f"* `{n}`: {ABLATIONS[n].doc}" for n in data.spec.ablations)
                out += [f"## Ablations of the KG method, heads fixed — {part.tag}, {sem} answer "
                        "semantics\n", what + "\n", _table(abl, short=True),
                        images(f"{part.tag}-{sem}-ablations")]
        out.append(_latency_section(part))
    out += ["## Accuracy vs bytes per sample\n", BYTES_PER_SAMPLE_NOTE + "\n"]
    return "\n".join(out)


def write_report(data: ReportData, out_dir: str | Path) -> list[Path]:
    """Write ``report.md``, ``report.json`` and the figures into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figures = _figures(data, out)
    md = out / "report.md"
    md.write_text(format_report_markdown(data, figures), encoding="utf-8")
    doc = data.to_dict()
    doc["figures"] = [{"file": p.name, "section": s, "what": cap} for s, cap, p in figures]
    js = out / "report.json"
    js.write_text(json.dumps(doc, indent=2, ensure_ascii=False) + "\n", encoding="utf-8")
    return [md, js, *(p for _, _, p in figures)]
