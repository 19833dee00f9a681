"""``gmark bench``: generate V2V-GoT-QA questions, score answer files, convert official assets.

    gmark bench questions --kit KIT [--rules official|corrected] --out Q.json
    gmark bench eval --questions Q.json --answers A.jsonl [--out REPORT.json] [--kit KIT]
    gmark bench compare --questions Q.json --records R.jsonl [R2.jsonl ...] [--out REPORT.json]
    gmark bench assets-import --assets NPY_DIR --out KIT.jsonl.gz [--scenes-dir DIR]
    gmark bench assets-export --kit KIT --out NPY_DIR
    gmark bench make --kit KIT --profile realistic|oracle [--rules official|corrected]
                     [--seed S] [--history H] [--min-history M] --out DIR
    gmark bench run --bench DIR --method gmark|ego-only|late-fusion|flat [...] [--no-trust]
                    [--out DIR]
    gmark bench comm --bench DIR --out comm.json [--models DIR] [--semantics ...] [--no-trust]
    gmark bench trust --bench DIR --attack ghost|remove|shift|pose [--models DIR] --out T.json

``eval`` prints one table line per node and, with ``--out``, writes the JSON report. The NQ9
collision rate needs the ground-truth boxes of future frames: questions written by
``bench questions`` carry them (``gmark_future_gt_boxes_bev``); for other question files pass
``--kit``; without either the collision keys are left out of the report.

``compare`` classes generated answers and question texts (up to the first ``?``) against released
records as exact / within one rounding step / other (``gmark_rdf.bench.compare``).

``make`` writes scene JSON files, questions and a manifest (``gmark_rdf.bench.make``); ``run``
answers every question with each method given (``gmark_rdf.bench.run``), writes
``answers_<method>.jsonl`` (record + ``outputs``), ``report_<method>.json`` and
``results.md`` / ``results.json`` (our rows beside the published ones; the model files that
answered with their sha256) into ``--out``
(default: the bench folder), and prints the Markdown table.
"""

from __future__ import annotations

import argparse
import gzip
import json
import sys
from collections import Counter
from pathlib import Path
from typing import Any

# heavy modules (numpy, the heads) are imported inside the functions that use them: see
# gmark_rdf.cli.main on start-up
COMMANDS = {"bench": "V2V-GoT-QA questions, evaluation and assets"}


def _questions(args: argparse.Namespace) -> int:
    from gmark_rdf.bench.generate import check_usable, generate_question_set
    from gmark_rdf.bench.kit import load_kit_frames
    from gmark_rdf.bench.records import save_questions

    qs = check_usable(generate_question_set(load_kit_frames(args.kit), rules=args.rules), args.kit)
    save_questions(qs.records, args.out)
    summary = {
        "out": str(args.out),
        "rules": args.rules,
        "n_records": len(qs.records),
        "n_frames": qs.n_frames,
        "n_frames_used": qs.n_frames_used,
        "n_frames_skipped": qs.n_frames_skipped,
        "skipped": qs.skipped_by_reason(),
        "per_node": {f"nq{n}": c for n, c in sorted(Counter(r.node for r in qs.records).items())},
    }
    print(json.dumps(summary, indent=2))
    return 0


def _eval(args: argparse.Namespace) -> int:
    from gmark_rdf.bench.evaluate import answer_file_issues, evaluate, format_report_table
    from gmark_rdf.bench.kit import load_kit_frames
    from gmark_rdf.bench.records import load_answers, load_questions

    questions = load_questions(args.questions)
    answers = load_answers(args.answers)
    issues = answer_file_issues(questions, answers)
    if any(issues.values()):
        print(f"warning: {args.answers}: {issues['repeated']} answer(s) repeat a question (the "
              f"first is scored), {issues['unmatched']} match no question of {args.questions}, "
              f"{issues['ambiguous']} name no node and share their id across nodes (not scored)",
              file=sys.stderr)
    kit = load_kit_frames(args.kit) if args.kit else None
    report = evaluate(questions, answers, kit_frames=kit)
    missing = sum(int(r.get("n_missing_answers")) for r in report.nodes)
    if missing:
        print(f"warning: {args.answers}: {missing} of {len(questions)} question(s) have no "
              f"answer with text in 'outputs' (scored as empty answers)", file=sys.stderr)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(report.to_dict(), indent=2), encoding="utf-8")
    print(format_report_table(report))
    return 0


def _compare(args: argparse.Namespace) -> int:
    from gmark_rdf.bench.compare import compare_records, format_comparison
    from gmark_rdf.bench.records import load_questions

    reference = [r for path in args.records for r in load_questions(path)]
    comparison = compare_records(load_questions(args.questions), reference)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(comparison.to_dict(), indent=2), encoding="utf-8")
    print(format_comparison(comparison, show=args.show))
    return 0


def _assets_import(args: argparse.Namespace) -> int:
    from gmark_rdf.bench.assets import load_v2vgot_assets, to_scene_dict

    frames = load_v2vgot_assets(args.assets)
    with gzip.open(args.out, "wt", encoding="utf-8") as fh:
        for f in frames:
            fh.write(json.dumps(f) + "\n")
    if args.scenes_dir:
        args.scenes_dir.mkdir(parents=True, exist_ok=True)
        for f in frames:
            scene = to_scene_dict(f)
            (args.scenes_dir / f"{scene['scene_id']}.json").write_text(json.dumps(scene))
    print(json.dumps({"out": str(args.out), "n_frames": len(frames)}))
    return 0


def _assets_export(args: argparse.Namespace) -> int:
    from gmark_rdf.bench.assets import save_v2vgot_assets
    from gmark_rdf.bench.kit import load_kit_frames

    n = save_v2vgot_assets(load_kit_frames(args.kit), args.out)
    print(json.dumps({"out": str(args.out), "n_frames": n}))
    return 0


def _make(args: argparse.Namespace) -> int:
    from gmark_rdf.bench.make import make_benchmark

    manifest = make_benchmark(
        args.kit,
        args.out,
        profile=args.profile,
        rules=args.rules,
        seed=args.seed,
        history=args.history,
        min_history=args.min_history,
    )
    summary = {"out": str(args.out), "kit_source": manifest["kit"]["source"]["kind"]}
    print(json.dumps(summary | manifest["counts"], indent=2))
    return 0


def _run(args: argparse.Namespace) -> int:
    from gmark_rdf.bench.evaluate import format_report_table
    from gmark_rdf.bench.records import save_answers
    from gmark_rdf.bench.run import (
        bench_config,
        compute_table_values,
        describe_model_files,
        format_results_markdown,
        load_manifest,
        results_json,
        run_benchmark,
        run_label,
    )
    from gmark_rdf.errors import InputError
    from gmark_rdf.heads.retrieval import RetrievalConfig

    out = args.out or args.bench
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} is a file; bench run writes a folder of answers and "
                         "reports: give a folder")
    manifest = load_manifest(args.bench)
    runs = []
    retrieval = RetrievalConfig(semantics=args.semantics)
    heads = _heads(args, args.method)
    all_models = _learned_models(args, heads, args.method)
    model_files = describe_model_files({(m, args.semantics): _model_path(args, m)
                                        for m in all_models})  # as read, before the runs
    for method in args.method:
        cfg = bench_config(retrieval=retrieval, heads=heads, models=all_models.get(method),
                           trust=args.trust)
        run = run_benchmark(args.bench, method, cfg)
        out.mkdir(parents=True, exist_ok=True)  # once there is something to write
        save_answers(run.records, run.outputs, out / f"answers_{method}.jsonl")
        (out / f"report_{method}.json").write_text(
            json.dumps(run.report.to_dict(), indent=2), encoding="utf-8"
        )
        print(f"{method}: {run.wall_s:.1f} s", file=sys.stderr)
        print(format_report_table(run.report), file=sys.stderr)
        runs.append(run)
    table = format_results_markdown(
        [
            (run_label(r.method, manifest, retrieval, r.heads, r.trust),
             compute_table_values(r.report))
            for r in runs
        ]
    )
    (out / "results.md").write_text(table, encoding="utf-8")
    (out / "results.json").write_text(
        json.dumps(results_json(runs, manifest, retrieval, model_files), indent=2),
        encoding="utf-8"
    )
    print(table)
    return 0


def _out_file(path: Path) -> Path:
    """``--out`` as a file to write, checked before any work: not a folder."""
    from gmark_rdf.errors import InputError

    if path.is_dir():
        raise InputError(f"--out {path} is a folder; give the file to write (e.g. {path}/out.json)")
    return path


def _model_path(args: argparse.Namespace, method: str) -> Path:
    """``method``'s model file for ``--semantics``: in ``--models``, else the shipped one."""
    from gmark_rdf.heads.learned.model_file import default_model_path

    path = default_model_path(method, args.semantics)
    return args.models / path.name if args.models else path


def _learned_models(args: argparse.Namespace, heads: str, methods: list[str]) -> dict[str, Any]:
    """Every method's model file, all read before any run (a missing one is an input error
    naming it, before hours of answering are thrown away); empty for the rule heads."""
    from gmark_rdf.errors import ConfigError, InputError
    from gmark_rdf.heads.learned.model_file import load_models

    if heads != "learned":
        return {}
    out = {}
    for method in methods:
        try:
            out[method] = load_models(_model_path(args, method))
        except ConfigError as exc:
            raise InputError(f"{exc}; or answer with the rule heads (--heads rules)") from exc
    return out


def _heads(args: argparse.Namespace, methods: list[str]) -> str:
    """``--heads``, else learned when every method's model file is in ``--models`` (or the
    shipped folder), else rules — said on stderr, so a run without models is not mistaken for
    one with them."""
    if args.heads:
        return str(args.heads)
    missing = [p for p in (_model_path(args, m) for m in methods) if not p.is_file()]
    if args.models or not missing:
        return "learned"
    print(f"no model files {', '.join(p.name for p in missing)} in {missing[0].parent}: "
          "answering with the rule heads (gmark train builds them)", file=sys.stderr)
    return "rules"


def _comm(args: argparse.Namespace) -> int:
    from gmark_rdf.bench.comm import format_comm_summary, run_comm_bench
    from gmark_rdf.bench.run import bench_config, describe_model_files
    from gmark_rdf.heads.retrieval import RetrievalConfig

    out = _out_file(Path(args.out))
    heads = _heads(args, ["gmark"])
    models = _learned_models(args, heads, ["gmark"]).get("gmark")
    model_files = describe_model_files(
        {("gmark", args.semantics): _model_path(args, "gmark")} if models else {}
    )  # as read, before the runs
    cfg = bench_config(retrieval=RetrievalConfig(semantics=args.semantics), heads=heads,
                       models=models, trust=args.trust)
    result = run_comm_bench(args.bench, cfg) | {"model_files": model_files}
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2), encoding="utf-8")
    print(format_comm_summary(result))
    return 0


def _trust(args: argparse.Namespace) -> int:
    from gmark_rdf.bench.attacks import AttackConfig
    from gmark_rdf.bench.run import bench_config, describe_model_files
    from gmark_rdf.bench.trust import run_trust_bench
    from gmark_rdf.errors import ConfigError, InputError, Problem
    from gmark_rdf.heads.learned.model_file import load_models
    from gmark_rdf.heads.retrieval import RetrievalConfig

    def refuse(option: str, found: object, expected: str) -> InputError:
        return InputError(
            f"gmark bench trust: {option} {found} is not accepted; {expected}",
            [Problem(pointer=option, found=str(found), expected=expected)],
        )

    _out_file(args.out)
    if args.n < 1:
        raise refuse("--n", args.n, "an integer >= 1 (boxes the liar invents, drops or moves)")
    if args.seed < 0:
        raise refuse("--seed", args.seed, "an integer >= 0")
    if not 0 <= args.ghost_range_m < float("inf"):
        raise refuse("--ghost-range-m", args.ghost_range_m,
                     "metres >= 0 (0: the ego's whole sensor range)")
    attack_cfg = AttackConfig(
        n=args.n, ghost_range_m=args.ghost_range_m if args.ghost_range_m > 0 else None
    )
    models = None
    files: dict[tuple[str, str], Path] = {}
    if args.models:
        path = args.models / f"gmark-{args.semantics}.json"
        try:
            models = load_models(path)
        except ConfigError as exc:
            raise refuse("--models", args.models,
                         f"a folder holding a gmark model file {path.name} ({exc})") from exc
        files[("gmark", args.semantics)] = path
    model_files = describe_model_files(files)  # as read, before the runs
    cfg = bench_config(
        retrieval=RetrievalConfig(semantics=args.semantics),
        heads="learned" if models else "rules",
        models=models,
    )
    report = run_trust_bench(args.bench, args.attack, cfg, seed=args.seed, attack_cfg=attack_cfg)
    report["model_files"] = model_files
    if report["n_scenes_short"]:
        room = {"ghost": "free space for a ghost (see --ghost-range-m)",
                "remove": "real boxes of the liar to remove", "shift": "real boxes to shift"}
        print(f"warning: --n {args.n} per scene was more than {report['n_scenes_short']} of "
              f"{report['n_scenes']} scenes had {room[args.attack]}: "
              f"{report['n_attacked_observations']} placed in all, not "
              f"{args.n * report['n_scenes']} (trust.json: n_attacked_observations)",
              file=sys.stderr)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2), encoding="utf-8")
    print(json.dumps({k: v for k, v in report.items() if k != "scores"}, indent=2))
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    from gmark_rdf.bench.baselines import METHODS
    from gmark_rdf.cli.common import add_trust_argument
    from gmark_rdf.heads.retrieval import SEMANTICS
    from gmark_rdf.perception.detection import PROFILES
    from gmark_rdf.qa.rules import RULE_SETS

    bench = subparsers.add_parser("bench", help=COMMANDS["bench"])
    sub = bench.add_subparsers(dest="bench_command", metavar="SUBCOMMAND", required=True)

    q = sub.add_parser("questions", help="generate NQ1-NQ9 questions from a kit with poses")
    q.add_argument("--kit", required=True, type=Path,
                   help="kit .jsonl.gz, or a folder of its parts (not of several splits: "
                   "their scene indices collide)")
    q.add_argument("--rules", choices=sorted(RULE_SETS), default="official")
    q.add_argument("--out", required=True, type=Path, help="questions JSON to write")
    q.set_defaults(handler=_questions)

    e = sub.add_parser("eval", help="score an answers JSON Lines file against questions")
    e.add_argument("--questions", required=True, type=Path)
    e.add_argument("--answers", required=True, type=Path)
    e.add_argument("--out", type=Path, help="JSON report to write")
    e.add_argument("--kit", type=Path, help="kit for NQ9 collision boxes missing from questions")
    e.set_defaults(handler=_eval)

    c = sub.add_parser("compare", help="generated questions vs released records, text by text")
    c.add_argument("--questions", required=True, type=Path, help="generated questions")
    c.add_argument("--records", required=True, type=Path, nargs="+", help="released records")
    c.add_argument("--out", type=Path, help="JSON report to write (every difference)")
    c.add_argument("--show", type=int, default=10, help="differences to print (default 10)")
    c.set_defaults(handler=_compare)

    i = sub.add_parser("assets-import", help="official V2V-GoT npy folder -> kit .jsonl.gz")
    i.add_argument("--assets", required=True, type=Path)
    i.add_argument("--out", required=True, type=Path)
    i.add_argument("--scenes-dir", type=Path, help="also write one scene JSON (v1) per frame")
    i.set_defaults(handler=_assets_import)

    x = sub.add_parser("assets-export", help="kit -> official V2V-GoT npy folder")
    x.add_argument("--kit", required=True, type=Path)
    x.add_argument("--out", required=True, type=Path)
    x.set_defaults(handler=_assets_export)

    m = sub.add_parser("make", help="kit -> scene JSON files + questions + manifest")
    m.add_argument("--kit", required=True, type=Path, help="one kit split file (.jsonl.gz)")
    m.add_argument("--profile", choices=sorted(PROFILES), default="realistic")
    m.add_argument("--rules", choices=sorted(RULE_SETS), default="official")
    m.add_argument("--seed", type=int, default=0, help="seed of the detection model")
    m.add_argument("--history", type=int, default=5, help="earlier frames per scene (10 Hz)")
    m.add_argument(
        "--min-history",
        type=int,
        default=0,
        help="skip frames with fewer earlier frames with poses (default 0: build every frame, "
        "with the history available)",
    )
    m.add_argument("--out", required=True, type=Path)
    m.set_defaults(handler=_make)

    r = sub.add_parser("run", help="answer and score a bench folder with one or more methods")
    r.add_argument("--bench", required=True, type=Path, help="folder written by bench make")
    r.add_argument("--method", required=True, nargs="+", choices=METHODS)
    r.add_argument("--out", type=Path, help="folder for answers and results (default: --bench)")
    r.add_argument(
        "--semantics",
        choices=SEMANTICS,
        default="official",
        help="answer semantics of the heads: official (what the benchmark's labels mean, quirks "
        "included) or corrected (what a vehicle should be told); see gmark_rdf/heads/SEMANTICS.md",
    )
    r.add_argument(
        "--heads",
        choices=("learned", "rules"),
        help="learned: the trained models (gmark train); rules: the deterministic rule heads "
        "(default: learned when the model files are found, else rules)",
    )
    r.add_argument(
        "--models",
        type=Path,
        help="folder of <method>-<semantics>.json model files (default: the shipped models)",
    )
    add_trust_argument(r)
    r.set_defaults(handler=_run)

    cm = sub.add_parser("comm", help="bytes per sample of the V2X evidence message (beside JSON "
                                     "and the scene KG as Turtle) and every node's score after "
                                     "the messages' round trip")
    cm.add_argument("--bench", required=True, type=Path, help="folder written by bench make")
    cm.add_argument("--out", required=True, type=Path, help="comm.json to write")
    cm.add_argument("--semantics", choices=SEMANTICS, default="official",
                    help="answer semantics of the heads (default official, as bench run)")
    cm.add_argument("--heads", choices=("learned", "rules"),
                    help="default: learned when the model files are found, else rules")
    cm.add_argument("--models", type=Path, help="folder of gmark-<semantics>.json model files")
    add_trust_argument(cm)
    cm.set_defaults(handler=_comm)

    t = sub.add_parser("trust", help="a lying partner: trust flags, scores with and without")
    t.add_argument("--bench", required=True, type=Path, help="folder written by bench make")
    t.add_argument("--attack", required=True, choices=("ghost", "remove", "shift", "pose"))
    t.add_argument("--out", required=True, type=Path, help="trust.json to write")
    t.add_argument("--seed", type=int, default=0, help="seed of the attack (default 0)")
    t.add_argument("--n", type=int, default=2, help="ghosts, removed or shifted boxes per scene")
    t.add_argument(
        "--ghost-range-m",
        type=float,
        default=25.0,
        help="ghosts in the ego's free space within this of the ego (0: its whole sensor range)",
    )
    t.add_argument("--semantics", choices=SEMANTICS, default="official")
    t.add_argument(
        "--models",
        type=Path,
        help="folder with gmark-<semantics>.json: learned heads, trust ψ vs masked "
        "(default: rule heads, Q1-Q4 candidates with vs without flagged hypotheses)",
    )
    t.set_defaults(handler=_trust)


if __name__ == "__main__":  # pragma: no cover
    sys.exit("use: gmark bench ...")
