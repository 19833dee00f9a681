"""SHACL validation with pyshacl (the reference engine), returning a typed report.

``level="core"`` uses ``shapes/gmark-core.ttl`` (core constraints, fast: the ingest default);
``level="full"`` adds ``shapes/gmark-sparql.ttl`` (SHACL-SPARQL cross-node invariants).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Final, Literal

import pyoxigraph as ox
import rdflib
from pyshacl import validate as pyshacl_validate
from rdflib.namespace import SH

from gmark_rdf.errors import InputError, Problem
from gmark_rdf.resources import resource_dir

Level = Literal["core", "full"]
LEVELS: Final = ("core", "full")
_SHAPE_FILES: Final = {"core": ("gmark-core.ttl",), "full": ("gmark-core.ttl", "gmark-sparql.ttl")}


@dataclass(frozen=True, slots=True, kw_only=True)
class Violation:
    focus: str
    path: str | None
    message: str
    severity: str
    shape: str
    value: str | None

    def to_dict(self) -> dict[str, Any]:
        return {
            "focus": self.focus,
            "path": self.path,
            "message": self.message,
            "severity": self.severity,
            "shape": self.shape,
            "value": self.value,
        }


@dataclass(frozen=True, slots=True, kw_only=True)
class ValidationReport:
    conforms: bool
    level: str
    violations: tuple[Violation, ...]
    report_graph: rdflib.Graph

    def to_dict(self) -> dict[str, Any]:
        return {
            "conforms": self.conforms,
            "level": self.level,
            "violation_count": len(self.violations),
            "violations": [v.to_dict() for v in self.violations],
        }

    def to_turtle(self) -> str:
        return self.report_graph.serialize(format="turtle")


@lru_cache(maxsize=2)
def shapes_graph(level: Level = "core") -> rdflib.Graph:
    if level not in LEVELS:
        raise InputError(
            f"unknown validation level {level!r}",
            [Problem(pointer="/level", found=repr(level), expected="core or full")],
        )
    g = rdflib.Graph()
    for name in _SHAPE_FILES[level]:
        g.parse(resource_dir("shapes") / name, format="turtle")
    return g


def _term(t: ox.NamedNode | ox.BlankNode | ox.Literal | Any) -> rdflib.term.Node:
    if isinstance(t, ox.NamedNode):
        return rdflib.URIRef(t.value)
    if isinstance(t, ox.BlankNode):
        return rdflib.BNode(t.value)
    if isinstance(t, ox.Literal):
        if t.language:
            return rdflib.Literal(t.value, lang=t.language)
        return rdflib.Literal(t.value, datatype=rdflib.URIRef(t.datatype.value))
    raise TypeError(f"unsupported term {t!r}")


def to_rdflib_graph(quads: Iterable[ox.Quad]) -> rdflib.Graph:
    """An rdflib ``Graph`` of one scene's quads (graph names dropped)."""
    g = rdflib.Graph()
    add = g.add
    for q in quads:
        add((_term(q.subject), _term(q.predicate), _term(q.object)))  # type: ignore[arg-type]
    return g


def validate_graph(data: rdflib.Graph, level: Level = "core") -> ValidationReport:
    """Validate an rdflib graph against the shapes of ``level``."""
    conforms, report, _ = pyshacl_validate(
        data,
        shacl_graph=shapes_graph(level),
        inference="none",
        advanced=True,
        allow_warnings=True,
    )
    assert isinstance(report, rdflib.Graph)
    violations = []
    for r in report.subjects(rdflib.RDF.type, SH.ValidationResult):

        def one(p: rdflib.URIRef, r: rdflib.term.Node = r) -> str | None:
            v = report.value(r, p)
            return None if v is None else str(v)

        violations.append(
            Violation(
                focus=one(SH.focusNode) or "",
                path=one(SH.resultPath),
                message=one(SH.resultMessage) or "",
                severity=(one(SH.resultSeverity) or "").rsplit("#", 1)[-1],
                shape=one(SH.sourceShape) or "",
                value=one(SH.value),
            )
        )
    violations.sort(key=lambda v: (v.focus, v.path or "", v.message))
    return ValidationReport(
        conforms=bool(conforms), level=level, violations=tuple(violations), report_graph=report
    )


def validate_quads(quads: Iterable[ox.Quad], level: Level = "core") -> ValidationReport:
    return validate_graph(to_rdflib_graph(quads), level)
