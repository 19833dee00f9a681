"""``gmark report``: every method, ablation and the plan-copy row on one or more bench folders.

    resolve_model_files(methods, semantics, heads, models_dir) -> (heads, {(method, sem): path})
    build_report(spec) -> ReportData          answer, score and time everything (no I/O but reads)
    ReportData.to_dict() -> report.json       every number, with what produced it

For each bench folder (``gmark bench make``) and each answer semantics asked for, every method
(``bench.baselines.METHODS``) and every ablation of the KG method (``ABLATIONS``, its heads
fixed) is answered afresh by ``bench.run.run_benchmark`` — results of an earlier ``gmark bench
run`` in the folder are not reused, so every row comes from the report's own configuration
(both name their model files the same way, ``bench.run.describe_model_files``). The plan-copy
answerer (``bench.plan_copy``; no heads, so once per folder) and the per-stage latency of the KG
method on the folder's own scenes (``bench.latency``, the heads of the first semantics) are
added. The Markdown page and its figures are written by ``bench.report_page`` from
:class:`ReportData`.

Heads are the same for the whole report: the learned heads (one model file per method and
semantics, ``gmark train``) or the rule heads. Without ``--heads`` the learned ones are used
when every model file is found, else the report refuses to start and says how to go on.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gmark_rdf.bench.baselines import ABLATIONS, METHODS
from gmark_rdf.bench.kit import describe_kit_inputs
from gmark_rdf.bench.latency import LatencyReport, measure_bench_latency
from gmark_rdf.bench.plan_copy import METHOD as PLAN_COPY
from gmark_rdf.bench.plan_copy import run_plan_copy
from gmark_rdf.bench.run import (
    COLUMNS,
    PUBLISHED,
    PUBLISHED_FIELDS_NOTE,
    MethodRun,
    bench_config,
    compute_table_values,
    describe_model_files,
    load_manifest,
    run_benchmark,
    run_label,
)
from gmark_rdf.errors import InputError, Problem
from gmark_rdf.heads.chain import HEAD_KINDS, HeadsConfig
from gmark_rdf.heads.learned.model_file import default_model_path, load_models
from gmark_rdf.heads.retrieval import SEMANTICS, RetrievalConfig

REPORT_FORMAT = "gmark-report/1"
#: fields the papers do not print but the report does (after the COLUMNS table)
EXTRA_COLUMNS: tuple[tuple[str, int, str], ...] = (
    ("NQ4 existence F1", 4, "existence_f1"),
    ("NQ5 F1@2", 5, "f1@2"),
    ("NQ5 action acc", 5, "action_accuracy"),
    ("NQ7 F1@2", 7, "f1@2"),
    ("NQ7 action acc", 7, "action_accuracy"),
    ("NQ8 acc", 8, "accuracy"),
    ("NQ9 L2 3 s (m)", 9, "l2_3s"),
)
BYTES_PER_SAMPLE_NOTE = (
    "Accuracy vs bytes per sample is not drawn: no V2V message format exists yet (issue 12 "
    "defines one and measures its bytes per sample). The figure needs that size; none is "
    "invented here."
)


def resolve_model_files(
    methods: Sequence[str],
    semantics: Sequence[str],
    heads: str | None,
    models_dir: Path | None,
) -> tuple[str, dict[tuple[str, str], Path]]:
    """The heads of the report and, for the learned ones, the model file of each (method,
    semantics). ``heads`` None: learned when ``models_dir`` is given or every shipped model file
    exists; a missing file is an InputError that names it and what to pass instead."""
    if heads is not None and heads not in HEAD_KINDS:
        raise InputError(f"heads must be one of {', '.join(HEAD_KINDS)}, got {heads!r}")
    if heads == "rules":
        if models_dir is not None:
            raise InputError(
                "--models gives the learned heads' files; with --heads rules it would be "
                "ignored: drop one of them",
                [Problem(pointer="--models", found=str(models_dir), expected="no --models")],
            )
        return "rules", {}
    files = {
        (m, s): (models_dir / f"{m}-{s}.json" if models_dir else default_model_path(m, s))
        for m in methods
        for s in semantics
    }
    missing = [p for p in files.values() if not p.is_file()]
    if missing:
        folder = models_dir or default_model_path("gmark", "official").parent
        raise InputError(
            f"no trained models for {', '.join(p.stem for p in missing)} in {folder}: pass "
            "--heads rules for the rule heads, or --models DIR with the files `gmark train` "
            "writes (<method>-<semantics>.json)",
            [
                Problem(pointer="--models", found=f"{p} does not exist",
                        expected="a model file written by `gmark train`")
                for p in missing
            ],
        )
    return "learned", files


@dataclass(frozen=True, slots=True, kw_only=True)
class ReportSpec:
    """What to report on. ``model_files``: (method, semantics) -> file, for learned heads."""

    benches: tuple[Path, ...]
    methods: tuple[str, ...] = METHODS
    semantics: tuple[str, ...] = ("official",)
    heads: str = "rules"
    trust: bool = True  # the heads use the KG's trust (``HeadsConfig.trust``; --no-trust)
    model_files: Mapping[tuple[str, str], Path] = field(default_factory=dict)
    ablations: tuple[str, ...] = tuple(ABLATIONS)
    latency_scenes: int = 200
    seed: int = 0

    def __post_init__(self) -> None:
        problems = [
            Problem(pointer=f"--{what}", found=v, expected="one of " + ", ".join(allowed))
            for what, values, allowed in (
                ("methods", self.methods, METHODS),
                ("semantics", self.semantics, SEMANTICS),
                ("ablations", self.ablations, tuple(ABLATIONS)),
            )
            for v in values
            if v not in allowed
        ]
        if self.heads not in HEAD_KINDS:
            problems.append(Problem(pointer="--heads", found=self.heads,
                                    expected="one of " + ", ".join(HEAD_KINDS)))
        if not self.benches or not self.methods or not self.semantics:
            problems.append(Problem(pointer="--bench/--methods/--semantics", found="none",
                                    expected="at least one of each"))
        if self.latency_scenes < 0:
            problems.append(Problem(pointer="--latency-scenes", found=str(self.latency_scenes),
                                    expected="0 (no latency) or more scenes"))
        if self.heads == "learned":
            problems += [
                Problem(pointer="--models", found=f"no model file for {m}-{s}",
                        expected="a model file per method and semantics")
                for m, s in self.needed_models()
                if (m, s) not in self.model_files
            ]
        if problems:
            raise InputError("the report's configuration is not valid", problems)

    def needed_models(self) -> list[tuple[str, str]]:
        """Every (method, semantics) the report answers with heads."""
        methods = needed_methods(self.methods, self.ablations, self.latency_scenes)
        return [(m, s) for m in methods for s in self.semantics]


def needed_methods(
    methods: Sequence[str], ablations: Sequence[str], latency_scenes: int
) -> list[str]:
    """The methods whose heads a report runs: ``methods``, and the KG method for its ablations
    and its latency."""
    return list(dict.fromkeys([*methods, *(["gmark"] if ablations or latency_scenes else [])]))


@dataclass(frozen=True, slots=True, kw_only=True)
class ReportRow:
    """One scored run: a method, an ablation (of gmark) or plan-copy, on one bench."""

    bench: str  # "b1", "b2", … in the order given
    kind: str  # "method", "ablation" or "plan-copy"
    semantics: str | None  # None for plan-copy (it has no heads)
    label: str
    run: MethodRun

    def values(self, columns: Sequence[tuple[str, int, str]] = COLUMNS) -> tuple[float | None, ...]:
        return compute_table_values(self.run.report, columns)

    def to_dict(self) -> dict[str, Any]:
        return {
            "bench": self.bench,
            "kind": self.kind,
            "method": self.run.method,
            "ablation": self.run.ablation,
            "heads": self.run.heads,
            "trust": self.run.trust,
            "semantics": self.semantics,
            "label": self.label,
            "table": dict(zip([c for c, _, _ in COLUMNS], self.values(), strict=True)),
            "extra": dict(
                zip([c for c, _, _ in EXTRA_COLUMNS], self.values(EXTRA_COLUMNS), strict=True)
            ),
            "report": self.run.report.to_dict(),
            "wall_s": round(self.run.wall_s, 3),
        }


@dataclass(frozen=True, slots=True, kw_only=True)
class BenchPart:
    tag: str
    path: Path
    manifest: Mapping[str, Any]
    latency: LatencyReport | None
    latency_semantics: str

    @property
    def inputs(self) -> str:
        return describe_kit_inputs(self.manifest)

    def to_dict(self) -> dict[str, Any]:
        m = self.manifest
        return {
            "tag": self.tag,
            "path": str(self.path),
            "inputs": self.inputs,
            "kit_source": m["kit"]["source"],
            "kit_sha256": m["kit"].get("sha256"),
            **{k: m.get(k) for k in ("profile", "rules", "seed", "history_frames")},
            "counts": m.get("counts", {}),
            "latency": None if self.latency is None else {
                **self.latency.to_dict(), "semantics": self.latency_semantics,
            },
        }


@dataclass(frozen=True, slots=True, kw_only=True)
class ReportData:
    spec: ReportSpec
    benches: tuple[BenchPart, ...]
    rows: tuple[ReportRow, ...]

    def method_rows(self, bench: str, semantics: str) -> list[ReportRow]:
        """The methods of ``bench`` under ``semantics``, then its plan-copy row."""
        return [r for r in self.rows if r.bench == bench and (
            (r.kind == "method" and r.semantics == semantics) or r.kind == "plan-copy")]

    def ablation_rows(self, bench: str, semantics: str) -> list[ReportRow]:
        """The KG method's row (when it ran) and its ablations' of ``bench`` under ``semantics``."""
        return [r for r in self.rows if r.bench == bench and r.semantics == semantics and (
            r.kind == "ablation" or (r.kind == "method" and r.run.method == "gmark"))]

    def to_dict(self) -> dict[str, Any]:
        spec = self.spec
        return {
            "format": REPORT_FORMAT,
            "configuration": {
                "benches": [str(b) for b in spec.benches],
                "methods": list(spec.methods),
                "semantics": list(spec.semantics),
                "heads": spec.heads,
                "trust": spec.trust,
                "model_files": describe_model_files(spec.model_files),
                "ablations": list(spec.ablations),
                "latency_scenes": spec.latency_scenes,
                "seed": spec.seed,
            },
            "columns": [{"column": c, "node": n, "field": k} for c, n, k in COLUMNS],
            "extra_columns": [{"column": c, "node": n, "field": k} for c, n, k in EXTRA_COLUMNS],
            "benches": [b.to_dict() for b in self.benches],
            "rows": [r.to_dict() for r in self.rows],
            "published": [
                {"label": label, "table": dict(zip([c for c, _, _ in COLUMNS], v, strict=True))}
                for label, v in PUBLISHED
            ],
            "published_fields_note": PUBLISHED_FIELDS_NOTE,
            "bytes_per_sample": None,
            "bytes_per_sample_note": BYTES_PER_SAMPLE_NOTE,
        }


def heads_config(spec: ReportSpec, method: str, semantics: str) -> HeadsConfig:
    """The heads ``method`` answers with under ``semantics`` (its model file loaded)."""
    models = load_models(spec.model_files[(method, semantics)]) if spec.heads == "learned" else None
    return bench_config(retrieval=RetrievalConfig(semantics=semantics), heads=spec.heads,
                        models=models, trust=spec.trust)


Progress = Callable[[str], None]


def _bench_rows(spec: ReportSpec, configs: Mapping[tuple[str, str], HeadsConfig], tag: str,
                bench: Path, manifest: Mapping[str, Any], prefix: str, progress: Progress
                ) -> list[ReportRow]:
    rows: list[ReportRow] = []

    def add(row: ReportRow) -> None:
        rows.append(row)
        progress(f"{tag} {row.semantics or '-'} {row.run.ablation or row.run.method}: "
                 f"{row.run.wall_s:.1f} s")

    for sem in spec.semantics:
        retrieval = RetrievalConfig(semantics=sem)
        for method in spec.methods:
            run = run_benchmark(bench, method, configs[(method, sem)])
            add(ReportRow(bench=tag, kind="method", semantics=sem, run=run,
                          label=prefix + run_label(method, manifest, retrieval, run.heads,
                                                   run.trust)))
        for name in spec.ablations:
            run = run_benchmark(bench, "gmark", configs[("gmark", sem)], ablation=name)
            label = (f"{run_label('gmark', manifest, retrieval, run.heads, run.trust)}, "
                     f"ablation {name}")
            add(ReportRow(bench=tag, kind="ablation", semantics=sem, run=run,
                          label=prefix + label))
    pc = run_plan_copy(bench)
    add(ReportRow(bench=tag, kind="plan-copy", semantics=None, run=pc,
                  label=prefix + run_label(PLAN_COPY, manifest, heads="none")))
    return rows


def build_report(spec: ReportSpec, progress: Progress | None = None) -> ReportData:
    """Answer, score and time everything ``spec`` asks for (see the module docstring);
    ``progress`` is told of each run as it ends."""
    progress = progress or (lambda _: None)
    configs = {(m, s): heads_config(spec, m, s) for m, s in spec.needed_models()}
    manifests = [load_manifest(b) for b in spec.benches]  # every folder checked before any run
    parts: list[BenchPart] = []
    rows: list[ReportRow] = []
    several = len(spec.benches) > 1
    for i, (bench, manifest) in enumerate(zip(spec.benches, manifests, strict=True), start=1):
        tag = f"b{i}"
        rows += _bench_rows(spec, configs, tag, bench, manifest, f"{tag} · " if several else "",
                            progress)
        latency = None
        if spec.latency_scenes:
            latency = measure_bench_latency(bench, configs[("gmark", spec.semantics[0])],
                                            max_scenes=spec.latency_scenes, seed=spec.seed)
            progress(f"{tag} latency: {latency.n_scenes} scenes")
        parts.append(BenchPart(tag=tag, path=bench, manifest=manifest, latency=latency,
                               latency_semantics=spec.semantics[0]))
    return ReportData(spec=spec, benches=tuple(parts), rows=tuple(rows))
