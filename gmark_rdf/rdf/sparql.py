"""SPARQL text from ``queries/*.rq`` and safe execution with typed bindings.

Values are never formatted into query text: they are bound as pyoxigraph terms through
``substitutions``. User queries are checked before they run: ``SERVICE`` and ``LOAD`` are
refused (both engines would fetch URLs or files).
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from functools import cache
from typing import Final

import pyoxigraph as ox

from gmark_rdf.errors import QueryError
from gmark_rdf.resources import resource_dir

XSD: Final = "http://www.w3.org/2001/XMLSchema#"
_FORBIDDEN = re.compile(r"\b(SERVICE|LOAD)\b", re.IGNORECASE)
_STRINGS_AND_COMMENTS = re.compile(
    r'"""(?:.|\n)*?"""|\'\'\'(?:.|\n)*?\'\'\'|"(?:[^"\\\n]|\\.)*"|\'(?:[^\'\\\n]|\\.)*\'|<[^<>\s]*>|#[^\n]*'
)


@cache
def load_query(name: str) -> str:
    """The text of ``queries/<name>.rq``."""
    path = resource_dir("queries") / f"{name}.rq"
    if not path.is_file():
        raise QueryError(f"no query named {name!r} in {path.parent}")
    return path.read_text(encoding="utf-8")


def double(value: float) -> ox.Literal:
    """An xsd:double literal (pyoxigraph maps a Python float to xsd:double)."""
    return ox.Literal(float(value))


def with_values(query: str, var: str, nodes: Iterable[ox.NamedNode]) -> str:
    """``query`` (a SELECT) restricted to ``?var`` in ``nodes`` by a trailing VALUES clause
    (SPARQL 1.1 §10.2.2). The IRIs are written by pyoxigraph, never taken from user text."""
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", var):
        raise ValueError(f"not a variable name: {var!r}")
    terms = " ".join(str(ox.NamedNode(n.value)) for n in nodes)
    return f"{query}\nVALUES ?{var} {{ {terms} }}\n"


_UPDATE_START: Final = re.compile(
    r"^\s*(?:(?:PREFIX\s+\S*:\s*<[^>]*>|BASE\s+<[^>]*>|#[^\n]*)\s*)*"
    r"(INSERT|DELETE|DROP|CLEAR|LOAD|CREATE|ADD|MOVE|COPY|WITH)\b", re.IGNORECASE)


def invalid_query(exc: SyntaxError, text: str) -> QueryError:
    """The error for query text pyoxigraph cannot parse; says where an update belongs."""
    hint = ("; it is an update: send it as application/sparql-update or a form's update= "
            "field" if _UPDATE_START.match(text) else "")
    return QueryError(f"the query is not valid SPARQL: {exc}{hint}")


def check_user_query(text: str) -> None:
    """Refuse queries that would reach outside the store (SERVICE, LOAD) or do not parse."""
    bare = _STRINGS_AND_COMMENTS.sub(" ", text)
    found = _FORBIDDEN.search(bare)
    if found:
        raise QueryError(
            f"{found.group(1).upper()} is not allowed in queries: "
            "gmark-rdf only queries its own store",
        )
