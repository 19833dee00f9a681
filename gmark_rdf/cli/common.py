"""What several command modules share: reading scene JSON (or a V2X message set), writing
files and printing JSON.

Standard library and :mod:`gmark_rdf.errors` only (start-up: see :mod:`gmark_rdf.cli.main`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, Final

from gmark_rdf.errors import InputError, Problem

GRAPH_FORMATS: Final = ("ttl", "trig", "nt", "nq", "jsonld")
SUFFIX_FORMATS: Final = {".ttl": "ttl", ".trig": "trig", ".nt": "nt", ".nq": "nq",
                         ".jsonld": "jsonld"}
SHACL_ENGINES: Final = ("auto", "shacl", "pyshacl")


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
    # bad JSON or text encoding, ints past Python's 4300 digits; nested past the decoder's depth
    except (ValueError, RecursionError) as exc:
        raise InputError(
            f"{path} is not valid JSON",
            [Problem(pointer="/", found=f"invalid JSON: {exc}", expected="a JSON document")],
        ) from exc


def read_scene(path: str) -> Any:
    """A scene JSON document, or a V2X message set (``gmark msg encode``) decoded into one."""
    from gmark_rdf.comm.envelope import body_kind, message_set_to_scene

    raw = read_json(path)
    return message_set_to_scene(raw) if body_kind(raw) == "messages" else raw


def write_atomic(path: Path, data: bytes) -> None:
    """``data`` into ``path`` whole or not at all; a folder at ``path`` is an input error (and
    leaves no temporary file behind)."""
    if path.is_dir():
        raise InputError(f"{path} is a folder; give the file to write")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    tmp.replace(path)


def print_json(obj: Any) -> None:
    print(json.dumps(obj, indent=2, ensure_ascii=False))


def graph_format(output: str | None, fmt: str | None) -> str:
    if fmt:
        return fmt
    if output:
        return SUFFIX_FORMATS.get(Path(output).suffix.lower(), "ttl")
    return "ttl"


def add_engine_argument(p: argparse.ArgumentParser) -> None:
    """``--engine`` of the commands that validate (:func:`gmark_rdf.rdf.shacl.resolve_engine`)."""
    p.add_argument("--engine", choices=SHACL_ENGINES, default="auto",
                   help="SHACL engine: auto (default) = the Rust shacl engine when installed, "
                        "else pyshacl (the reference); the JSON output names the one that ran")


def add_trust_argument(p: argparse.ArgumentParser) -> None:
    """``--no-trust`` of the commands that answer (``heads.chain.HeadsConfig.trust``)."""
    p.add_argument("--no-trust", dest="trust", action="store_false",
                   help="do not use the KG's trust: the rule heads keep the hypotheses that "
                        "conflict with the ego's free space (a claim of partners alone where the "
                        "ego sees nothing) as Q1-Q4 candidates, the learned heads get the trust "
                        "features masked (default: trust is used; answers and results say which)")
