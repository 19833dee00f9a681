"""``gmark validate | query | answer | schema | demo``: the core KG commands (``build``: see
:mod:`gmark_rdf.cli.build`)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from gmark_rdf.cli.common import (
    SUFFIX_FORMATS,
    add_engine_argument,
    add_trust_argument,
    print_json,
    read_scene,
)
from gmark_rdf.errors import InputError, NotFoundError, Problem

COMMANDS = {
    "validate": "validate a scene graph file (or a scene JSON) with SHACL",
    "query": "run a SPARQL query file against an on-disk store",
    "answer": "answer V2V-GoT-QA questions (Q1–Q9) on a scene, JSON out",
    "schema": "print the JSON Schema of scene JSON v1",
    "demo": "synthesize a cooperative scene and run the whole pipeline",
}


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("validate", help=COMMANDS["validate"])
    p.add_argument("file", help="graph file (.ttl .trig .nt .nq .jsonld) or scene .json")
    p.add_argument("--level", choices=("core", "full"), default="full")
    p.add_argument("--report", choices=("json", "ttl"), default="json")
    add_engine_argument(p)
    p.set_defaults(handler=cmd_validate)

    p = sub.add_parser("query", help=COMMANDS["query"])
    p.add_argument("query", help="SPARQL query file (.rq)")
    p.add_argument("--store", required=True, help="store folder (made by `gmark build --store`)")
    p.add_argument(
        "--bind",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="typed binding: <iri>, a number, true/false, or a string (in double quotes, \"...\", "
        "for one that starts with < or reads as a number)",
    )
    p.add_argument("--results", choices=("json", "csv", "tsv", "xml"), default="json")
    p.set_defaults(handler=cmd_query)

    p = sub.add_parser(
        "answer",
        help=COMMANDS["answer"],
        description="Answer Q1–Q9 for one asker, as GET /kg/{id}/answers/{task} does: the same "
        "JSON (one object for one task, a list for `all`). Q5–Q9 run the graph-of-thoughts "
        "chain (each question's context from the predicted parent answers) over the KG.",
    )
    p.add_argument("scene", help="scene JSON file, or - for stdin")
    p.add_argument("--task", required=True, help="q1 … q9, or all")
    p.add_argument("--asker", help="agent id of the asker (default: the ego)")
    p.add_argument(
        "--engine",
        choices=("sparql", "memory"),
        default="sparql",
        help="sparql (default): store the scene's graph and answer from it alone, as the "
        "service does (Q1–Q4 of the rule heads by SPARQL, the rest from the KG rebuilt from the "
        "graph); memory: everything from the KG built in memory",
    )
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
    p.add_argument(
        "--heads",
        choices=("learned", "rules"),
        help="learned: the gmark method's trained models (gmark train); rules: the rule heads "
        "(default: learned when a model file for the semantics is installed, else rules)",
    )
    p.add_argument(
        "--models",
        type=Path,
        help="folder of gmark-<semantics>.json model files (default: the shipped models); "
        "implies --heads learned",
    )
    add_trust_argument(p)
    p.set_defaults(handler=cmd_answer)

    p = sub.add_parser("schema", help=COMMANDS["schema"])
    p.set_defaults(handler=cmd_schema)

    p = sub.add_parser("demo", help=COMMANDS["demo"])
    p.add_argument("--seed", type=int, default=7)
    p.add_argument("--agents", type=int, default=2)
    p.add_argument("--out", default="out/demo", help="folder for the demo's files")
    p.set_defaults(handler=cmd_demo)


# ---------------------------------------------------------------- commands


def _load_graph_file(path: Path) -> list[Any]:
    import pyoxigraph as ox

    fmt = SUFFIX_FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise InputError(
            f"cannot tell the RDF format of {path.name}",
            [
                Problem(
                    pointer="/",
                    found=path.suffix or "no suffix",
                    expected="one of "
                    + ", ".join(SUFFIX_FORMATS)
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
    from gmark_rdf.pipeline import build_scene_graph, validate_scene_graph
    from gmark_rdf.rdf.shacl import resolve_engine, validate_quads

    engine = resolve_engine(args.engine)
    path = Path(args.file)
    if path.suffix.lower() == ".json":
        report, _ = validate_scene_graph(build_scene_graph(read_scene(args.file)), args.level,
                                         engine)
    else:
        report = validate_quads(_load_graph_file(path), args.level, engine)
    if args.report == "ttl":
        sys.stdout.write(report.to_turtle())
    else:
        print_json(report.to_dict() | {"engine": report.engine})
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
    if len(value) >= 2 and value[0] == value[-1] == '"':  # a string as written: "<3", "12"
        return name, ox.Literal(value[1:-1])
    if value.startswith("<"):
        try:
            if not value.endswith(">"):
                raise ValueError("no closing '>'")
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
    from gmark_rdf.heads.answers import (
        TASKS,
        answer_stored,
        answer_tasks,
        check_tasks,
        heads_config,
    )
    from gmark_rdf.pipeline import build_scene_graph
    from gmark_rdf.rdf.store import OxigraphStore
    from gmark_rdf.scene import parse_scene
    from gmark_rdf.scene.edit import with_agent_state

    tasks = TASKS if args.task.lower() == "all" else check_tasks((args.task,))
    heads = args.heads or ("learned" if args.models else None)  # --models: use them
    cfg = heads_config(args.semantics, heads, args.models, args.trust)
    scene = parse_scene(read_scene(args.scene))
    asker = args.asker or scene.ego.agent_id
    if args.trajectory is not None:
        scene = with_agent_state(
            scene, asker, plan=_parse_trajectory(args.trajectory), plan_dt_s=args.trajectory_dt
        )
    sg = build_scene_graph(scene)
    if args.engine == "memory":
        answers = answer_tasks(sg.kg, asker, tasks, cfg)
    else:
        store = OxigraphStore()
        store.put_scene(sg.scene.scene_id, sg.text)
        answers = answer_stored(store, sg.scene.scene_id, asker, tasks, cfg)
    out = [a.to_dict() for a in answers]
    print_json(out[0] if len(out) == 1 else out)
    return 0


def _parse_trajectory(text: str) -> list[list[float]]:
    try:
        value = json.loads(text)
    except (ValueError, RecursionError) as exc:  # bad JSON, an int past 4300 digits, too deep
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

    print_json(scene_json_schema())
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from gmark_rdf.cli.sim import unsatisfiable
    from gmark_rdf.demo import run_demo

    try:
        print_json(run_demo(seed=args.seed, agents=args.agents, out_dir=Path(args.out)))
    except ValueError as exc:
        raise unsatisfiable("run the demo", exc, f"--agents {args.agents}") from exc
    return 0
