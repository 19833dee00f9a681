"""``gmark report``: a Markdown report with PNG figures over one or more bench folders.

    gmark report --bench DIR [DIR ...] --out REPORT_DIR [--heads learned|rules] [--models DIR]
                 [--semantics official corrected] [--methods M ...] [--ablations all|none|A ...]
                 [--latency-scenes N] [--seed S] [--no-trust]

Answers every question of each folder (``gmark bench make``) with every method, the KG method's
ablations and the plan-copy answerer, scores them, times the KG method's stages on the folder's
scenes, and writes ``report.md``, ``report.json`` (every number) and ``*.png`` into REPORT_DIR
(``gmark_rdf.bench.report``, ``gmark_rdf.bench.report_page``). Results of an earlier ``gmark
bench run`` are not reused: everything is answered afresh with the heads given here.

Heads: ``--heads learned`` (the model files of ``--models DIR``, default the shipped ones),
``--heads rules``; without ``--heads``, learned when every model file is found, else exit 2 with
what to pass. The heads use the KG's trust unless ``--no-trust`` (``HeadsConfig.trust``).
Exit codes: 0 written, 2 bad input (a folder, a model file, an option), 1 a
model file that does not fit this code.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from gmark_rdf.cli.common import add_trust_argument

COMMANDS = {"report": "Markdown report with figures: every method, ablations, latency"}
SEMANTICS_NAMES = ("official", "corrected")


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    from gmark_rdf.bench.baselines import ABLATIONS, METHODS

    p = sub.add_parser("report", help=COMMANDS["report"], description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--bench", required=True, nargs="+", type=Path, metavar="DIR",
                   help="bench folders written by gmark bench make")
    p.add_argument("--out", required=True, type=Path, metavar="REPORT_DIR",
                   help="folder for report.md, report.json and the .png figures")
    p.add_argument("--heads", choices=("learned", "rules"),
                   help="learned: trained models (gmark train); rules: the rule heads (default: "
                        "learned when the model files are found, else an error saying so)")
    p.add_argument("--models", type=Path, metavar="DIR",
                   help="folder of <method>-<semantics>.json model files (implies learned heads)")
    p.add_argument("--semantics", nargs="+", choices=SEMANTICS_NAMES, default=["official"],
                   metavar="S", help="answer semantics of the heads, official and/or corrected: "
                   "one set of rows each (default official)")
    p.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS), metavar="M",
                   help=f"methods to compare: {', '.join(METHODS)} (default: all)")
    p.add_argument("--ablations", nargs="+", choices=["all", "none", *ABLATIONS], default=["all"],
                   metavar="A", help="ablations of the KG method, its heads fixed: all, none, or "
                   f"some of {', '.join(ABLATIONS)} (default all)")
    p.add_argument("--latency-scenes", type=int, default=200, metavar="N",
                   help="scenes of each folder the latency is measured on (0: none; default 200)")
    p.add_argument("--seed", type=int, default=0, metavar="S",
                   help="picks the latency scenes when a folder has more (default 0)")
    add_trust_argument(p)
    p.set_defaults(handler=cmd_report)


def _ablations(names: list[str]) -> tuple[str, ...]:
    from gmark_rdf.bench.baselines import ABLATIONS
    from gmark_rdf.errors import InputError, Problem

    if len(names) > 1 and ({"all", "none"} & set(names)):
        raise InputError("--ablations takes all, none, or ablation names, not a mix",
                         [Problem(pointer="--ablations", found=" ".join(names),
                                  expected="all | none | " + " ".join(ABLATIONS))])
    if names == ["all"]:
        return tuple(ABLATIONS)
    return () if names == ["none"] else tuple(dict.fromkeys(names))


def cmd_report(args: argparse.Namespace) -> int:
    from gmark_rdf.bench.report import (
        ReportSpec,
        build_report,
        needed_methods,
        resolve_model_files,
    )
    from gmark_rdf.bench.report_page import write_report
    from gmark_rdf.errors import InputError

    if args.out.exists() and not args.out.is_dir():
        raise InputError(f"--out {args.out} is a file; give a folder for the report")
    ablations = _ablations(args.ablations)
    methods = tuple(dict.fromkeys(args.methods))
    semantics = tuple(dict.fromkeys(args.semantics))
    heads, files = resolve_model_files(
        needed_methods(methods, ablations, args.latency_scenes), semantics, args.heads,
        args.models,
    )
    spec = ReportSpec(benches=tuple(args.bench), methods=methods, semantics=semantics,
                      heads=heads, trust=args.trust, model_files=files, ablations=ablations,
                      latency_scenes=args.latency_scenes, seed=args.seed)
    data = build_report(spec, progress=lambda line: print(line, file=sys.stderr))
    written = write_report(data, args.out)
    print(json.dumps({"out": str(args.out), "heads": heads, "trust": args.trust,
                      "rows": len(data.rows),
                      "written": [p.name for p in written]}, indent=2))
    return 0
