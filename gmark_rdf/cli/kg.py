"""``gmark build | validate | query | answer | schema | demo``: the core KG commands."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from gmark_rdf.errors import InputError, NotFoundError, Problem

GRAPH_FORMATS = ("ttl", "trig", "nt", "nq", "jsonld")
_SUFFIX_FORMATS = {".ttl": "ttl", ".trig": "trig", ".nt": "nt", ".nq": "nq", ".jsonld": "jsonld"}


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("build", help="scene JSON → KG → RDF (prints a JSON summary)")
    p.add_argument("scene", help="scene JSON file (SCENE_FORMAT.md v1), or - for stdin")
    p.add_argument("-o", "--output", help="write the scene graph to this file")
    p.add_argument(
        "--format", choices=GRAPH_FORMATS, help="graph format (default: from -o suffix, else ttl)"
    )
    p.add_argument("--validate", action="store_true", help="validate with the SHACL shapes")
    p.add_argument(
        "--level", choices=("core", "full"), default="full", help="shapes for --validate"
    )
    p.add_argument("--store", help="also put the scene graph into the on-disk store at this folder")
    p.set_defaults(handler=cmd_build)

    p = sub.add_parser("validate", help="validate a scene graph file (or a scene JSON) with SHACL")
    p.add_argument("file", help="graph file (.ttl .trig .nt .nq .jsonld) or scene .json")
    p.add_argument("--level", choices=("core", "full"), default="full")
    p.add_argument("--report", choices=("json", "ttl"), default="json")
    p.set_defaults(handler=cmd_validate)

    p = sub.add_parser("query", help="run a SPARQL query file against an on-disk store")
    p.add_argument("query", help="SPARQL query file (.rq)")
    p.add_argument("--store", required=True, help="store folder (made by `gmark build --store`)")
    p.add_argument(
        "--bind",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="typed binding: <iri>, a number, true/false, or a string",
    )
    p.add_argument("--results", choices=("json", "csv", "tsv", "xml"), default="json")
    p.set_defaults(handler=cmd_query)

    p = sub.add_parser("answer", help="answer a retrieval question (Q1–Q4) on a scene, JSON out")
    p.add_argument("scene", help="scene JSON file, or - for stdin")
    p.add_argument("--task", required=True, help="q1, q2, q3, q4 or all")
    p.add_argument("--asker", help="agent id of the asker (default: the ego)")
    p.add_argument("--engine", choices=("sparql", "memory"), default="sparql")
    p.add_argument(
        "--trajectory",
        help="answer for this planned trajectory of the asker instead of its reported one: "
        'JSON [[x, y], ...] in the ego frame, metres (e.g. "[[5,0],[10,0.5]]")',
    )
    p.add_argument("--trajectory-dt", type=float, help="seconds between its waypoints")
    p.add_argument(
        "--semantics",
        choices=("corrected", "official"),
        default="corrected",
        help="corrected: what the asker should be told (default); official: what the "
        "V2V-GoT-QA labels mean, quirks included (see README)",
    )
    p.set_defaults(handler=cmd_answer)

    p = sub.add_parser("schema", help="print the JSON Schema of scene JSON v1")
    p.set_defaults(handler=cmd_schema)

    p = sub.add_parser("demo", help="synthesize a cooperative scene and run the whole pipeline")
    p.add_argument("--seed", type=int, default=7)
    p.add_argument("--agents", type=int, default=2)
    p.add_argument("--out", default="out/demo", help="folder for the demo's files")
    p.set_defaults(handler=cmd_demo)


# ---------------------------------------------------------------- helpers


def read_json(path: str) -> Any:
    """Decode a JSON file (``-``: stdin). Bytes go to ``json.loads`` as they are: it takes
    UTF-8/16/32 and ignores a UTF-8 byte order mark, as the HTTP API does."""
    try:
        data = sys.stdin.buffer.read() if path == "-" else Path(path).read_bytes()
    except OSError as exc:
        raise InputError(
            f"cannot read {path}: {exc.strerror}",
            [Problem(pointer="/", found=path, expected="a readable file")],
        ) from exc
    try:
        return json.loads(data)
    except ValueError as exc:  # bad JSON or text encoding, ints past Python's 4300 digits
        raise InputError(
            f"{path} is not valid JSON",
            [Problem(pointer="/", found=f"invalid JSON: {exc}", expected="a JSON document")],
        ) from exc


def _write_atomic(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    tmp.replace(path)


def _print(obj: Any) -> None:
    print(json.dumps(obj, indent=2, ensure_ascii=False))


def _graph_format(output: str | None, fmt: str | None) -> str:
    if fmt:
        return fmt
    if output:
        return _SUFFIX_FORMATS.get(Path(output).suffix.lower(), "ttl")
    return "ttl"


# ---------------------------------------------------------------- commands


def cmd_build(args: argparse.Namespace) -> int:
    from gmark_rdf.pipeline import build_scene_graph, validate_scene_graph
    from gmark_rdf.rdf.journal import open_store_folder
    from gmark_rdf.rdf.store import serialize_quads

    sg = build_scene_graph(read_json(args.scene))
    summary: dict[str, Any] = {
        "scene_id": sg.scene.scene_id,
        "counts": sg.counts(),
        "timings_ms": sg.timings_ms,
    }
    status = 0
    if args.validate:
        report, ms = validate_scene_graph(sg, args.level)
        summary["timings_ms"]["validate_ms"] = ms
        summary["validation"] = report.to_dict()
        status = 0 if report.conforms else 1
    if status == 0 and args.output:
        fmt = _graph_format(args.output, args.format)
        _write_atomic(Path(args.output), serialize_quads(sg.quads, fmt))
        summary["output"] = {"path": args.output, "format": fmt}
    if status == 0 and args.store:
        store = open_store_folder(args.store)
        try:
            store.put_scene(sg.scene.scene_id, sg.text)
        finally:
            store.close()
        summary["store"] = args.store
    if not args.output and not args.store and args.format:
        sys.stdout.write(serialize_quads(sg.quads, args.format).decode("utf-8"))
        return status
    _print(summary)
    return status


def _load_graph_file(path: Path) -> list[Any]:
    import pyoxigraph as ox

    fmt = _SUFFIX_FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise InputError(
            f"cannot tell the RDF format of {path.name}",
            [
                Problem(
                    pointer="/",
                    found=path.suffix or "no suffix",
                    expected="one of "
                    + ", ".join(_SUFFIX_FORMATS)
                    + " (RDF/XML is not accepted), or .json",
                )
            ],
        )
    from gmark_rdf.rdf.store import FORMATS

    try:
        data = path.read_bytes()
        return list(ox.parse(data, format=FORMATS[fmt]))
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror}") from exc
    except SyntaxError as exc:
        raise InputError(
            f"{path.name} is not valid {fmt}",
            [Problem(pointer="/", found=str(exc), expected=f"a {fmt} document")],
        ) from exc


def cmd_validate(args: argparse.Namespace) -> int:
    from gmark_rdf.pipeline import build_scene_graph
    from gmark_rdf.rdf.shacl import to_rdflib_graph, validate_graph

    path = Path(args.file)
    if path.suffix.lower() == ".json":
        quads_or_triples: list[Any] = build_scene_graph(read_json(args.file)).quads
    else:
        quads_or_triples = _load_graph_file(path)
    report = validate_graph(to_rdflib_graph(quads_or_triples), args.level)
    if args.report == "ttl":
        sys.stdout.write(report.to_turtle())
    else:
        _print(report.to_dict())
    return 0 if report.conforms else 1


def parse_binding(text: str) -> tuple[str, Any]:
    import pyoxigraph as ox

    from gmark_rdf.rdf.sparql import double

    name, sep, value = text.partition("=")
    if not sep or not name.isidentifier():
        raise InputError(
            f"bad binding {text!r}",
            [
                Problem(
                    pointer="/bind",
                    found=repr(text),
                    expected="NAME=VALUE with NAME a variable name",
                )
            ],
        )
    if value.startswith("<") and value.endswith(">"):
        try:
            return name, ox.NamedNode(value[1:-1])
        except ValueError as exc:
            raise InputError(
                f"bad binding {text!r}: {exc}",
                [Problem(pointer="/bind", found=repr(text), expected="NAME=<absolute IRI>")],
            ) from exc
    if value in ("true", "false"):
        return name, ox.Literal(
            value, datatype=ox.NamedNode("http://www.w3.org/2001/XMLSchema#boolean")
        )
    try:
        return name, ox.Literal(int(value))
    except ValueError:
        pass
    try:
        return name, double(float(value))
    except ValueError:
        return name, ox.Literal(value)


def cmd_query(args: argparse.Namespace) -> int:
    import pyoxigraph as ox

    from gmark_rdf.errors import QueryError
    from gmark_rdf.rdf.journal import open_store_folder
    from gmark_rdf.rdf.sparql import check_user_query, invalid_query

    try:
        text = Path(args.query).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(
            f"cannot read {args.query}: {getattr(exc, 'strerror', None) or exc}",
            [Problem(pointer="/", found=args.query, expected="a readable UTF-8 SPARQL file")],
        ) from exc
    check_user_query(text)
    bindings = dict(parse_binding(b) for b in args.bind)
    try:
        store = open_store_folder(args.store, read_only=True).store
    except NotFoundError as exc:
        raise NotFoundError(f"{exc} (create one with `gmark build --store`)") from exc
    try:
        result = store.query(text, substitutions={ox.Variable(k): v for k, v in bindings.items()})
    except SyntaxError as exc:
        raise invalid_query(exc, text) from exc
    except RuntimeError as exc:  # e.g. --bind of a variable the query does not project
        raise QueryError(f"the query cannot run: {exc}") from exc
    if isinstance(result, ox.QueryTriples):
        sys.stdout.write((ox.serialize(result, format=ox.RdfFormat.TURTLE) or b"").decode())
        return 0
    fmt = {
        "json": ox.QueryResultsFormat.JSON,
        "csv": ox.QueryResultsFormat.CSV,
        "tsv": ox.QueryResultsFormat.TSV,
        "xml": ox.QueryResultsFormat.XML,
    }[args.results]
    sys.stdout.write((result.serialize(format=fmt) or b"").decode())
    sys.stdout.write("\n")
    return 0


def cmd_answer(args: argparse.Namespace) -> int:
    from gmark_rdf.heads.retrieval import (
        TASKS,
        RetrievalConfig,
        answer_all_from_kg,
        answer_all_from_store,
        check_task,
    )
    from gmark_rdf.pipeline import build_scene_graph
    from gmark_rdf.rdf.store import OxigraphStore
    from gmark_rdf.scene import parse_scene
    from gmark_rdf.scene.edit import with_agent_state

    tasks = tuple(TASKS) if args.task.lower() == "all" else (check_task(args.task),)
    cfg = RetrievalConfig(semantics=args.semantics)
    scene = parse_scene(read_json(args.scene))
    asker = args.asker or scene.ego.agent_id
    if args.trajectory is not None:
        scene = with_agent_state(
            scene, asker, plan=_parse_trajectory(args.trajectory), plan_dt_s=args.trajectory_dt
        )
    sg = build_scene_graph(scene)
    if args.engine == "memory":
        answers = answer_all_from_kg(sg.kg, asker, tasks, cfg)
    else:
        store = OxigraphStore()
        store.put_scene(sg.scene.scene_id, sg.text)
        answers = answer_all_from_store(store, sg.scene.scene_id, asker, tasks, cfg)
    out = [a.to_dict() for a in answers]
    _print(out[0] if len(out) == 1 else out)
    return 0


def _parse_trajectory(text: str) -> list[list[float]]:
    try:
        value = json.loads(text)
    except ValueError as exc:  # bad JSON, or an int past Python's 4300 digits
        raise InputError(
            "--trajectory is not JSON",
            [
                Problem(
                    pointer="/trajectory", found=text[:80], expected="JSON like [[5,0],[10,0.5]]"
                )
            ],
        ) from exc
    if not isinstance(value, list) or not value:
        raise InputError(
            "--trajectory must be a non-empty list of points",
            [
                Problem(
                    pointer="/trajectory", found=text[:80], expected="JSON like [[5,0],[10,0.5]]"
                )
            ],
        )
    return value


def cmd_schema(args: argparse.Namespace) -> int:
    from gmark_rdf.scene import scene_json_schema

    _print(scene_json_schema())
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from gmark_rdf.cli.sim import unsatisfiable
    from gmark_rdf.demo import run_demo

    try:
        _print(run_demo(seed=args.seed, agents=args.agents, out_dir=Path(args.out)))
    except ValueError as exc:
        raise unsatisfiable("run the demo", exc, f"--agents {args.agents}") from exc
    return 0
