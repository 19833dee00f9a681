"""``gmark build``: scene JSON → KG → RDF, for one scene or a batch.

One scene (one ``.json`` file, or ``-`` for stdin): prints a JSON summary (counts, timings,
the SHACL result with ``--validate``), writes the graph with ``-o`` (or to stdout with
``--format`` alone) and puts it into ``--store``; an invalid scene exits 2 with its problem
list and writes nothing, a non-conforming one exits 1 and writes nothing.

A batch (several inputs, a folder, or JSON Lines files; see :mod:`gmark_rdf.batch`): every
scene is built (``--workers N`` processes, default this one), the good ones are put into
``--store`` as they come (appended to a journal folder without loading it; one fsync at the
end), a bad one is named on stderr as it is met and listed with its problems in the summary,
and the run goes on. It exits 2 when any scene was left out for its input or (``--validate``)
its shapes, 1 when only for a defect of ours, else 0. ``-o`` writes one scene's graph, so a
batch refuses it: use ``--store DIR`` (then ``gmark query --store DIR``). The summary counts
``scenes``, ``ok``, ``failed``, ``stored`` (puts: a repeated scene id replaces the earlier
scene) and ``triples``, with ``seconds`` and ``scenes_per_s`` from the first input read to
the store closed.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from gmark_rdf.cli.common import (
    GRAPH_FORMATS,
    add_engine_argument,
    graph_format,
    print_json,
    read_scene,
    write_atomic,
)
from gmark_rdf.errors import InputError, Problem

COMMANDS = {"build": "scene JSON → KG → RDF: one scene (graph out) or a batch into --store"}
_DESCRIPTION = (
    "Scene JSON → KG → RDF. One .json file (or - for stdin) is one scene: a JSON summary, the "
    "graph with -o, exit 2 for an invalid scene, 1 for a non-conforming one. Anything else is "
    "a batch: every good scene goes into --store, each bad one is listed in the summary, and "
    "the run exits 2 at the end if any scene was left out.")


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("build", help=COMMANDS["build"], description=_DESCRIPTION)
    p.add_argument("scenes", nargs="+", metavar="SCENE",
                   help="scene JSON file, or - for stdin (one scene); several files, folders "
                        "(their *.json, *.jsonl, *.jsonl.gz) or JSON Lines files (.jsonl, "
                        ".jsonl.gz: one scene per line) make a batch")
    p.add_argument("-o", "--output", help="write the scene graph to this file (one scene only)")
    p.add_argument(
        "--format", choices=GRAPH_FORMATS, help="graph format (default: from -o suffix, else ttl)"
    )
    p.add_argument("--validate", action="store_true", help="validate with the SHACL shapes")
    p.add_argument(
        "--level", choices=("core", "full"), default="full", help="shapes for --validate"
    )
    add_engine_argument(p)
    p.add_argument("--store", help="also put the scene graph(s) into the on-disk store at this "
                                   "folder (a journal store when new)")
    p.add_argument("--workers", type=_workers, default=0, metavar="N",
                   help="batch: build in N worker processes (default 0: in this process)")
    p.add_argument("--progress", action="store_true",
                   help="batch: show a progress bar on stderr even when it is not a terminal")
    p.set_defaults(handler=cmd_build)


def _workers(text: str) -> int:
    if not text.isdigit():
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of processes (0 or more)")
    return int(text)


def cmd_build(args: argparse.Namespace) -> int:
    from gmark_rdf.batch import STDIN, is_jsonl

    one = args.scenes[0]
    if len(args.scenes) == 1 and (one == STDIN or not (Path(one).is_dir() or is_jsonl(one))):
        return build_one(args)
    return build_batch(args)


def build_one(args: argparse.Namespace) -> int:
    from gmark_rdf.pipeline import build_scene_graph, validate_scene_graph
    from gmark_rdf.rdf.iri import scene_graph_iri
    from gmark_rdf.rdf.journal import open_scene_writer
    from gmark_rdf.rdf.shacl import resolve_engine
    from gmark_rdf.rdf.store import serialize_quads

    # an engine that is not installed is refused before any work
    engine = resolve_engine(args.engine) if args.validate else "pyshacl"
    sg = build_scene_graph(read_scene(args.scenes[0]))
    summary: dict[str, Any] = {
        "scene_id": sg.scene.scene_id,
        "graph": scene_graph_iri(sg.scene.scene_id),  # what a SPARQL query binds
        "counts": sg.counts(),
        "timings_ms": sg.timings_ms,
    }
    status = 0
    if args.validate:
        report, ms = validate_scene_graph(sg, args.level, engine)
        summary["timings_ms"]["validate_ms"] = ms
        summary["validation"] = report.to_dict() | {"engine": report.engine}
        status = 0 if report.conforms else 1
    if status == 0 and args.output:
        fmt = graph_format(args.output, args.format)
        write_atomic(Path(args.output), serialize_quads(sg.quads, fmt))
        summary["output"] = {"path": args.output, "format": fmt}
    if status == 0 and args.store:
        store = open_scene_writer(args.store)
        try:
            store.put_scene(sg.scene.scene_id, sg.text)
        finally:
            store.close()
        summary["store"] = args.store
    if not args.output and not args.store and args.format:
        sys.stdout.write(serialize_quads(sg.quads, args.format).decode("utf-8"))
        return status
    print_json(summary)
    return status


def _refuse_graph_output(args: argparse.Namespace) -> None:
    if args.output or args.format:
        flag = "-o" if args.output else "--format"
        raise InputError(
            f"{flag} writes one scene's graph, and these inputs make a batch",
            [Problem(pointer="/output", found=" ".join(args.scenes)[:200],
                     expected="one .json scene file with -o/--format, or --store DIR to keep "
                              "every scene of a batch (then `gmark query --store DIR`)")])


def build_batch(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from gmark_rdf.batch import SceneBuilder, count_sources, iter_sources, plan_inputs
    from gmark_rdf.rdf.journal import open_scene_writer
    from gmark_rdf.rdf.shacl import resolve_engine

    _refuse_graph_output(args)
    engine = resolve_engine(args.engine) if args.validate else "pyshacl"
    files = plan_inputs(args.scenes)
    start = time.perf_counter()
    counts = {"scenes": 0, "ok": 0, "failed": 0, "stored": 0, "triples": 0}
    validate_ms = 0.0
    failures: list[dict[str, Any]] = []
    with SceneBuilder(workers=args.workers, validate=args.validate, level=args.level,
                      engine=engine) as builder:  # workers start before the store opens
        store = open_scene_writer(args.store, flush_each_write=False) if args.store else None
        bar = tqdm(total=count_sources(files), unit=" scenes", file=sys.stderr,
                   disable=not (args.progress or sys.stderr.isatty()))
        try:
            for outcome in builder.build(iter_sources(files)):
                counts["scenes"] += 1
                bar.update()
                if outcome.text is None:
                    counts["failed"] += 1
                    failures.append(outcome.failure_dict())
                    bar.write(f"gmark build: {outcome.where()}: {failures[-1]['error']}",
                              file=sys.stderr)
                    continue
                counts["ok"] += 1
                counts["triples"] += outcome.text.triples
                validate_ms += outcome.validate_ms or 0.0
                if store is not None and outcome.scene_id is not None:
                    store.put_scene(outcome.scene_id, outcome.text)
                    counts["stored"] += 1
        finally:
            bar.close()
            if store is not None:
                store.close()  # flushes what was stored, also when the run stops early
    seconds = time.perf_counter() - start
    summary: dict[str, Any] = counts | {
        "seconds": round(seconds, 3),
        "scenes_per_s": round(counts["scenes"] / seconds, 1) if seconds > 0 else None,
        "workers": args.workers,
        "store": args.store,
    }
    if args.validate:
        summary["validation"] = {"level": args.level, "engine": engine, "ms_per_scene": round(
            validate_ms / counts["ok"], 2) if counts["ok"] else None}
    summary["failures"] = failures
    print_json(summary)
    # 2: some scene was not stored because of its input (or its shapes); 1: only defects of ours
    if any(f["kind"] != "error" for f in failures):
        return 2
    return 1 if failures else 0
