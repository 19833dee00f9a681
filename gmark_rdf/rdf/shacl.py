"""SHACL validation with pyshacl (the reference engine), returning a typed report.

``level="core"`` uses ``shapes/gmark-core.ttl`` (core constraints, fast: the ingest default);
``level="full"`` adds ``shapes/gmark-sparql.ttl`` (SHACL-SPARQL cross-node invariants).

``validate_quads(..., engine=...)`` can run an optional, faster engine instead of pyshacl
(pyshacl stays the reference and the default); every engine returns the same typed report:

- ``"pyshacl"``: the reference (pure Python, holds the GIL; ~50-80 ms per 600-triple scene).
- ``"shacl"``: the ``shacl`` package from PyPI (a Rust engine; ~35-40x faster end to end,
  quads in, report out: ``bench/shacl_engines.py``). Supports every
  construct our shapes use, ``sh:sparql`` included; ``tests/rdf/test_shacl_engines.py`` checks
  that it agrees with pyshacl on conformance and on the (focus node, path) of each violation.
- ``"pyshacl-turbo"``: the ``pyshacl-turbo`` package (Rust, pySHACL-compatible API; ~7-8x).
- ``"auto"``: the fastest of those that is installed, else pyshacl.

Differences a reader of a report may see: a violation's ``message`` is the shape's
``sh:message`` when it has one (all engines), else engine-specific text; for a complex path
(sequence, inverse) ``path`` is the SPARQL property path (``(<a>/<b>)``) with the fast engines
and a blank-node label with pyshacl; ``shape`` is a blank-node label for anonymous property
shapes with every engine, with labels that differ between engines.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from functools import lru_cache
from importlib.util import find_spec
from typing import Any, Final, Literal

import pyoxigraph as ox
import rdflib
import rdflib.collection
from rdflib.namespace import SH

from gmark_rdf.errors import InputError, Problem
from gmark_rdf.rdf.materialize import SceneText, text_quads
from gmark_rdf.resources import resource_dir

Level = Literal["core", "full"]
LEVELS: Final = ("core", "full")
_SHAPE_FILES: Final = {"core": ("gmark-core.ttl",), "full": ("gmark-core.ttl", "gmark-sparql.ttl")}

Engine = Literal["pyshacl", "shacl", "pyshacl-turbo"]
ENGINES: Final = ("pyshacl", "shacl", "pyshacl-turbo")
_FAST_FIRST: Final = ("shacl", "pyshacl-turbo")  # fastest first (bench/shacl_engines.py)
_MODULES: Final = {"pyshacl": "pyshacl", "shacl": "shacl", "pyshacl-turbo": "pyshacl_turbo"}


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
    # pyshacl and pyshacl-turbo: the SHACL report graph; "shacl": None (see ``graph()``)
    report_graph: rdflib.Graph | None = None
    engine: str = "pyshacl"
    # the engine's own Turtle rendering of the report, made only when asked for
    report_turtle: Callable[[], str] | None = field(default=None, repr=False, compare=False)

    def to_dict(self) -> dict[str, Any]:
        return {
            "conforms": self.conforms,
            "level": self.level,
            "violation_count": len(self.violations),
            "violations": [v.to_dict() for v in self.violations],
        }

    def to_turtle(self) -> str:
        if self.report_graph is None and self.report_turtle is not None:
            return self.report_turtle()
        return self.graph().serialize(format="turtle")

    def graph(self) -> rdflib.Graph:
        """The SHACL validation report as an rdflib graph (parsed on demand for "shacl")."""
        if self.report_graph is not None:
            return self.report_graph
        if self.report_turtle is None:
            raise ValueError("this report has no report graph")
        return rdflib.Graph().parse(data=self.report_turtle(), format="turtle")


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
        add((_term(q.subject), _term(q.predicate), _term(q.object)))
    return g


def validate_graph(data: rdflib.Graph, level: Level = "core") -> ValidationReport:
    """Validate an rdflib graph against the shapes of ``level`` (with pyshacl)."""
    from pyshacl import validate as pyshacl_validate  # ~0.3 s to import: only when it runs

    conforms, report, _ = pyshacl_validate(
        data,
        shacl_graph=shapes_graph(level),
        inference="none",
        advanced=True,
        allow_warnings=True,
    )
    assert isinstance(report, rdflib.Graph)
    return _from_report_graph(bool(conforms), report, level, "pyshacl")


def _from_report_graph(conforms: bool, report: rdflib.Graph, level: Level, engine: str
                       ) -> ValidationReport:
    violations = []
    for r in report.subjects(rdflib.RDF.type, SH.ValidationResult):

        def one(p: rdflib.URIRef, r: rdflib.term.Node = r) -> str | None:
            v = report.value(r, p)
            return None if v is None else str(v)

        path = report.value(r, SH.resultPath)
        violations.append(
            Violation(
                focus=one(SH.focusNode) or "",
                path=None if path is None else str(path) if engine == "pyshacl" or isinstance(
                    path, rdflib.URIRef) else render_path(report, path),
                message=one(SH.resultMessage) or "",
                severity=(one(SH.resultSeverity) or "").rsplit("#", 1)[-1],
                shape=one(SH.sourceShape) or "",
                value=one(SH.value),
            )
        )
    violations.sort(key=lambda v: (v.focus, v.path or "", v.message))
    return ValidationReport(conforms=conforms, level=level, violations=tuple(violations),
                            report_graph=report, engine=engine)


def render_path(g: rdflib.Graph, path: rdflib.term.Node) -> str:
    """A SHACL path node of ``g`` in SPARQL property-path syntax: ``<p>``, ``^<p>``,
    ``(<a>/<b>)``, ``(<a>|<b>)``, ``(<p>)*`` / ``+`` / ``?``."""
    if isinstance(path, rdflib.URIRef):
        return f"<{path}>"
    for pred, fmt in ((SH.inversePath, "^{}"), (SH.zeroOrMorePath, "({})*"),
                      (SH.oneOrMorePath, "({})+"), (SH.zeroOrOnePath, "({})?")):
        inner = g.value(path, pred)
        if inner is not None:
            return fmt.format(render_path(g, inner))
    alt = g.value(path, SH.alternativePath)
    if alt is not None:
        return "(" + "|".join(render_path(g, p) for p in rdflib.collection.Collection(g, alt)) + ")"
    return "(" + "/".join(render_path(g, p) for p in rdflib.collection.Collection(g, path)) + ")"


@lru_cache(maxsize=1)
def available_engines() -> tuple[str, ...]:
    """The engines whose package is installed (pyshacl always is)."""
    return tuple(e for e in ENGINES if e == "pyshacl" or find_spec(_MODULES[e]) is not None)


def resolve_engine(engine: str) -> Engine:
    """``"auto"`` → the fastest installed engine (else pyshacl); a named engine must be
    installed (:class:`InputError` otherwise)."""
    have = available_engines()
    if engine == "auto":
        return next((e for e in _FAST_FIRST if e in have), "pyshacl")
    if engine not in ENGINES:
        raise InputError(f"unknown SHACL engine {engine!r}", [Problem(
            pointer="/engine", found=repr(engine), expected="auto or " + ", ".join(ENGINES))])
    if engine not in have:
        raise InputError(f"SHACL engine {engine!r} is not installed", [Problem(
            pointer="/engine", found=repr(engine),
            expected=f"pip install {engine}, or one of " + ", ".join(have))])
    return engine  # type: ignore[return-value]


def _shapes_text(level: Level) -> str:
    shapes_graph(level)  # validates ``level``
    return "\n".join((resource_dir("shapes") / n).read_text(encoding="utf-8")
                     for n in _SHAPE_FILES[level])


@lru_cache(maxsize=2)
def _shacl_rs_shapes(level: Level) -> Any:
    import shacl  # the optional Rust engine; compiled shapes are immutable and thread-safe

    return shacl.Shapes.from_turtle(_shapes_text(level))


@lru_cache(maxsize=2)
def _turbo_shapes(level: Level) -> Any:
    import pyshacl_turbo

    return pyshacl_turbo.compile_shapes(
        shapes_graph(level), advanced=True)


def _plain(term: str | None) -> str | None:
    """An N-Triples term as pyshacl's ``str()`` of it: IRI without ``<>``, blank-node label
    without ``_:`` (literals are passed through: use the engine's plain value for those)."""
    if term is None:
        return None
    if term.startswith("<") and term.endswith(">"):
        return term[1:-1]
    if term.startswith("_:"):
        return term[2:]
    return term


def _validate_shacl_rs(text: str, fmt: str, level: Level) -> ValidationReport:
    report = _shacl_rs_shapes(level).validate_text(text, format=fmt, allow_warnings=True)
    violations = []
    for r in report.results:
        path = r.path
        if path is not None and path.startswith("<") and path.endswith(">") and " " not in path:
            path = path[1:-1]  # a plain predicate: the IRI, as pyshacl reports it
        message = r.message or f"{r.component.removesuffix('ConstraintComponent')} constraint" + (
            "" if r.value_plain is None else f" violated by value {r.value_plain}")
        violations.append(Violation(
            focus=_plain(r.focus_node) or "", path=path, message=message, severity=r.severity,
            shape=_plain(r.source_shape) or "", value=r.value_plain))
    violations.sort(key=lambda v: (v.focus, v.path or "", v.message))
    return ValidationReport(conforms=bool(report.conforms), level=level,
                            violations=tuple(violations), engine="shacl",
                            report_turtle=lambda: str(report.serialize("turtle")))


def _validate_turbo(quads: Iterable[ox.Quad], level: Level) -> ValidationReport:
    store = ox.Store()
    store.bulk_extend(ox.Quad(q.subject, q.predicate, q.object) for q in quads)
    conforms, report, _ = _turbo_shapes(level).validate(store, allow_warnings=True)
    if not isinstance(report, rdflib.Graph):
        raise RuntimeError(f"pyshacl-turbo failed: {report}")
    return _from_report_graph(bool(conforms), report, level, "pyshacl-turbo")


def validate_quads(quads: Iterable[ox.Quad], level: Level = "core",
                   engine: str = "pyshacl") -> ValidationReport:
    """Validate one scene's quads (graph names dropped) against the shapes of ``level`` with
    ``engine`` (``"pyshacl"``, ``"shacl"``, ``"pyshacl-turbo"`` or ``"auto"``)."""
    which = resolve_engine(engine)
    if which == "shacl":
        # graph names are dropped, as in to_rdflib_graph: one scene is one graph
        data = ox.serialize([q.triple for q in quads], format=ox.RdfFormat.N_TRIPLES) or b""
        return _validate_shacl_rs(data.decode("utf-8"), "ntriples", level)
    if which == "pyshacl-turbo":
        return _validate_turbo(list(quads), level)
    return validate_graph(to_rdflib_graph(quads), level)


def validate_text(text: SceneText, level: Level = "core", engine: str = "pyshacl"
                  ) -> ValidationReport:
    """:func:`validate_quads` of a scene written by :func:`~gmark_rdf.rdf.materialize.to_text`
    (the ``shacl`` engine reads the text itself; the others get its quads)."""
    if resolve_engine(engine) == "shacl":
        return _validate_shacl_rs(text.body, "ntriples", level)
    return validate_quads(text_quads(text), level, engine)
