"""The optional fast SHACL engines agree with pyshacl (the reference): on conformance and on the
set of (focus node, path) violations, for the conforming fixture, every violating fixture of
``test_shapes.py`` and random scenes. Skipped, with the reason, when an engine isn't installed."""

from __future__ import annotations

import importlib.util

import pytest
import rdflib
from rdflib.namespace import SH

from gmark_rdf.pipeline import build_scene_graph
from gmark_rdf.rdf.shacl import (
    ENGINES,
    InputError,
    ValidationReport,
    available_engines,
    render_path,
    resolve_engine,
    validate_quads,
)
from gmark_rdf.scene.random import random_scene
from tests.rdf.test_shapes import (
    E1,
    H0,
    H1,
    HISTORY_VIOLATIONS,
    NS,
    PROV,
    SPARQL_HISTORY_VIOLATIONS,
    SPARQL_VIOLATIONS,
    VIOLATIONS,
    G,
    add,
    base_quads,
    drop,
    history_quads,
    view,
)

FAST = [e for e in ENGINES if e != "pyshacl"]
_MODULE = {"shacl": "shacl", "pyshacl-turbo": "pyshacl_turbo"}


def _engine_param(e: str) -> object:
    return pytest.param(e, id=e, marks=pytest.mark.skipif(
        importlib.util.find_spec(_MODULE[e]) is None,
        reason=f"optional SHACL engine {e!r} is not installed (pip install {e})"))


ENGINE_PARAMS = [_engine_param(e) for e in FAST]


def reference_keys(report: ValidationReport) -> set[tuple[str, str | None]]:
    """(focus, path) of pyshacl's results, paths rendered from its report graph (pyshacl's
    ``Violation.path`` is a blank-node label for a sequence or inverse path)."""
    g = report.graph()
    keys = set()
    for r in g.subjects(rdflib.RDF.type, SH.ValidationResult):
        p = g.value(r, SH.resultPath)
        path = None if p is None else str(p) if isinstance(p, rdflib.URIRef) else render_path(g, p)
        keys.add((str(g.value(r, SH.focusNode)), path))
    return keys


def keys(report: ValidationReport) -> set[tuple[str, str | None]]:
    return {(v.focus, v.path) for v in report.violations}


def assert_agree(quads: list, level: str, engine: str, same_count: bool = True
                 ) -> ValidationReport:
    ref = validate_quads(quads, level, engine="pyshacl")
    fast = validate_quads(quads, level, engine=engine)
    assert fast.engine == engine
    assert fast.conforms == ref.conforms
    assert keys(fast) == reference_keys(ref)
    if same_count:
        assert len(fast.violations) == len(ref.violations)
        assert sorted(v.severity for v in fast.violations) == sorted(
            v.severity for v in ref.violations)
    return fast


@pytest.mark.parametrize("engine", ENGINE_PARAMS)
@pytest.mark.parametrize("level", ["core", "full"])
def test_conforming_fixture_agrees(engine: str, level: str) -> None:
    report = assert_agree(base_quads(), level, engine)
    assert report.conforms and report.violations == ()


@pytest.mark.parametrize("engine", ENGINE_PARAMS)
@pytest.mark.parametrize("name", sorted(VIOLATIONS))
def test_core_violations_agree(engine: str, name: str) -> None:
    # a NaN breaks both bounds of a range; pyshacl reports the first only, the others both
    report = assert_agree(VIOLATIONS[name](base_quads()), "core", engine,
                          same_count=not name.endswith("not a number"))
    assert not report.conforms and report.violations
    for v in report.violations:
        assert v.focus.startswith("https://w3id.org/gmark/scene/shapes")
        assert v.severity == "Violation" and v.message and v.shape


def _lit(value: str, datatype: str) -> object:
    import pyoxigraph as ox

    return ox.Literal(value, datatype=G("http://www.w3.org/2001/XMLSchema#" + datatype))


# constructs of gmark-core.ttl that the fixtures of test_shapes.py do not break
MORE_VIOLATIONS = {
    "perspective of two hypotheses (sh:inversePath)": lambda q: add(
        q, H1, G(NS + "hasPerspective"), view(H0, "ego")),
    "source is not a CAV (sh:class)": lambda q: add(
        drop(q, E1, G(PROV + "wasAttributedTo")), E1, G(PROV + "wasAttributedTo"), H0),
    "confidence as a string (sh:datatype)": lambda q: add(
        drop(q, E1, G(NS + "confidence")), E1, G(NS + "confidence"), _lit("0.5", "string")),
    "unknown object class (sh:in)": lambda q: add(
        drop(q, E1, G(NS + "objectClass")), E1, G(NS + "objectClass"), G(NS + "Tree")),
    "negative sensor range (sh:minExclusive)": lambda q: add(
        drop(q, G("https://w3id.org/gmark/scene/shapes/agent/p"), G(NS + "sensorRange")),
        G("https://w3id.org/gmark/scene/shapes/agent/p"), G(NS + "sensorRange"),
        _lit("0.0", "double")),
}


@pytest.mark.parametrize("engine", ENGINE_PARAMS)
@pytest.mark.parametrize("name", sorted(MORE_VIOLATIONS))
def test_more_core_violations_agree(engine: str, name: str) -> None:
    report = assert_agree(MORE_VIOLATIONS[name](base_quads()), "core", engine)
    assert not report.conforms


def test_inverse_path_is_rendered_alike() -> None:
    """pyshacl's blank-node path and the fast engines' text name the same inverse path."""
    quads = MORE_VIOLATIONS["perspective of two hypotheses (sh:inversePath)"](base_quads())
    inverse = f"^<{NS}hasPerspective>"
    assert (view(H0, "ego").value, inverse) in reference_keys(validate_quads(quads, "core"))


@pytest.mark.parametrize("engine", ENGINE_PARAMS)
@pytest.mark.parametrize("name", sorted(SPARQL_VIOLATIONS))
def test_sparql_violations_agree(engine: str, name: str) -> None:
    quads = SPARQL_VIOLATIONS[name](base_quads())
    assert validate_quads(quads, "core", engine=engine).conforms  # only a SPARQL shape breaks
    report = assert_agree(quads, "full", engine)
    assert not report.conforms


@pytest.mark.parametrize("engine", ENGINE_PARAMS)
@pytest.mark.parametrize("name", sorted(HISTORY_VIOLATIONS))
def test_temporal_link_violations_agree(engine: str, name: str) -> None:
    assert not assert_agree(HISTORY_VIOLATIONS[name](history_quads()), "core", engine).conforms


@pytest.mark.parametrize("engine", ENGINE_PARAMS)
@pytest.mark.parametrize("name", sorted(SPARQL_HISTORY_VIOLATIONS))
def test_temporal_order_violations_agree(engine: str, name: str) -> None:
    quads = SPARQL_HISTORY_VIOLATIONS[name](history_quads())
    assert assert_agree(quads, "core", engine).conforms
    assert not assert_agree(quads, "full", engine).conforms


@pytest.mark.parametrize("engine", ENGINE_PARAMS)
@pytest.mark.parametrize("seed", range(6))
def test_random_scenes_agree(engine: str, seed: int) -> None:
    sg = build_scene_graph(random_scene(seed, n_agents=2 + seed % 3, n_objects=6 + 3 * seed))
    report = assert_agree(sg.quads, "core", engine)
    assert report.conforms, report.to_dict()


@pytest.mark.parametrize("engine", ENGINE_PARAMS)
def test_random_scene_with_a_broken_value_agrees(engine: str) -> None:
    """A violation in a random scene (not a hand-made fixture) is found by both, on one node."""
    import pyoxigraph as ox

    sg = build_scene_graph(random_scene(3))
    conf = "https://w3id.org/gmark/ns#confidence"
    victim = next(q for q in sg.quads if q.predicate.value == conf)
    quads = [q for q in sg.quads if q is not victim] + [ox.Quad(
        victim.subject, victim.predicate,
        ox.Literal("1.25", datatype=ox.NamedNode("http://www.w3.org/2001/XMLSchema#double")),
        victim.graph_name)]
    report = assert_agree(quads, "core", engine)
    assert keys(report) == {(victim.subject.value, conf)}
    assert report.violations[0].value == "1.25"


@pytest.mark.parametrize("engine", ENGINE_PARAMS)
def test_fast_report_serializes(engine: str) -> None:
    report = validate_quads(VIOLATIONS["confidence above 1"](base_quads()), "core", engine=engine)
    d = report.to_dict()
    assert d["violation_count"] == 1 and d["violations"][0]["focus"].endswith("/obs/e1")
    assert d["violations"][0]["path"] == "https://w3id.org/gmark/ns#confidence"
    g = report.graph()
    assert len(list(g.subjects(rdflib.RDF.type, SH.ValidationResult))) == 1
    assert "ValidationReport" in report.to_turtle()


def test_auto_picks_an_installed_engine_and_unknown_is_an_input_error() -> None:
    assert resolve_engine("auto") in available_engines()
    assert "pyshacl" in available_engines()
    if len(available_engines()) > 1:
        assert resolve_engine("auto") != "pyshacl"
    with pytest.raises(InputError):
        resolve_engine("no-such-engine")
    with pytest.raises(InputError):
        validate_quads(base_quads(), "core", engine="no-such-engine")
