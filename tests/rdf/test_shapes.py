"""Every shape has a conforming fixture (a built scene) and a violating one (the same graph,
changed in one place)."""

import pyoxigraph as ox
import pytest

from gmark_rdf.pipeline import build_scene_graph
from gmark_rdf.rdf.shacl import validate_quads
from tests.conftest import agent, obs, scene

NS = "https://w3id.org/gmark/ns#"
PROV = "http://www.w3.org/ns/prov#"
G = ox.NamedNode


def base_quads():
    raw = scene(
        [
            agent(
                "ego",
                "ego",
                planned_trajectory=[[10, 0], [20, 0]],
                observations=[obs("e1", 10.0, 0.0), obs("e2", 30.0, 0.0, 0.4)],
            ),
            agent("p", x=40.0, y=4.0, observations=[obs("p1", 10.4, 0.0), obs("p2", 50.0, 0.0)]),
        ],
        scene_id="shapes",
    )
    return build_scene_graph(raw).quads


def history_quads():
    """A scene whose hypothesis h0 (ego track t1) has a predecessor one frame earlier."""
    past = {
        "timestamp_s": 9.9,
        "coordinates": "ego",
        "agents": [agent("ego", "ego", observations=[obs("e1", 9.0, 0.0, track_id="t1")])],
    }
    raw = scene(
        [agent("ego", "ego", observations=[obs("e1", 10.0, 0.0, track_id="t1"),
                                           obs("e2", 30.0, 0.0)])],
        scene_id="shapes",
        history=[past],
    )
    return build_scene_graph(raw).quads


def node(kind, name):
    return G(f"https://w3id.org/gmark/scene/shapes/{kind}/{name}")


GRAPH = G("https://w3id.org/gmark/scene/shapes")
H0, H1 = node("hyp", "h0"), node("hyp", "h1")
E1 = node("obs", "e1")
EGO, P = node("agent", "ego"), node("agent", "p")
PLAN = G("https://w3id.org/gmark/scene/shapes/association/plan")


def drop(quads, s=None, p=None, o=None):
    return [
        q
        for q in quads
        if not (
            (s is None or q.subject == s)
            and (p is None or q.predicate == p)
            and (o is None or q.object == o)
        )
    ]


def add(quads, s, p, o):
    return [*quads, ox.Quad(s, p, o, GRAPH)]


def dbl(v):
    return ox.Literal(v)  # xsd:double (NaN, INF, -INF included)


def view(h, a):
    return G(f"{h.value}/view/{a}")


VIOLATIONS = {
    "detection without source": lambda q: drop(q, E1, G(PROV + "wasAttributedTo")),
    "detection with two sources": lambda q: add(q, E1, G(PROV + "wasAttributedTo"), P),
    "confidence above 1": lambda q: add(
        drop(q, E1, G(NS + "confidence")), E1, G(NS + "confidence"), dbl(1.5)
    ),
    "hypothesis without support": lambda q: drop(q, H1, G(PROV + "wasDerivedFrom")),
    "provenance agents differ from support sources": lambda q: drop(
        q, H0, G(NS + "provenanceAgent"), P
    ),
    "candidate with two detections": lambda q: add(q, H1, G(PROV + "wasDerivedFrom"), E1),
    "perspective without visibility": lambda q: drop(q, view(H0, "ego"), G(NS + "visibility")),
    "two visibility states": lambda q: add(
        q, view(H0, "ego"), G(NS + "visibility"), G(NS + "Occluded")
    ),
    "occluded without occluder": lambda q: add(
        drop(q, view(H0, "ego"), G(NS + "visibility")),
        view(H0, "ego"),
        G(NS + "visibility"),
        G(NS + "Occluded"),
    ),
    "visible with an occluder": lambda q: add(q, view(H0, "ego"), G(NS + "occludedBy"), H1),
    "no ego vehicle": lambda q: drop(q, EGO, None, G(NS + "EgoVehicle")),
    "uncertainty out of range": lambda q: add(
        drop(q, H0, G(NS + "uncertainty")), H0, G(NS + "uncertainty"), dbl(-0.1)
    ),
    # NaN compares false to every bound: bounds are doubles (pyshacl raised on NaN vs decimal)
    "hypothesis position not a number": lambda q: add(
        drop(q, H0, G(NS + "x")), H0, G(NS + "x"), dbl(float("nan"))
    ),
    "detection position infinite": lambda q: add(
        drop(q, E1, G(NS + "y")), E1, G(NS + "y"), dbl(float("-inf"))
    ),
    "confidence not a number": lambda q: add(
        drop(q, E1, G(NS + "confidence")), E1, G(NS + "confidence"), dbl(float("nan"))
    ),
    # the ranks reload.py rebuilds the association order from
    "detection index not an integer": lambda q: add(
        drop(q, E1, G(NS + "index")), E1, G(NS + "index"), ox.Literal("0")
    ),
    "detection with two indices": lambda q: add(q, E1, G(NS + "index"), ox.Literal(7)),
    "negative CAV index": lambda q: add(
        drop(q, P, G(NS + "index")), P, G(NS + "index"), ox.Literal(-1)
    ),
    "hypothesis without trust": lambda q: drop(q, H0, G(NS + "trust")),
    "trust above 1": lambda q: add(drop(q, H0, G(NS + "trust")), H0, G(NS + "trust"), dbl(1.2)),
    "free-space conflict with a partner's space": lambda q: add(
        q, H0, G(NS + "conflictsWithEgoFreeSpace"), P
    ),
    # the association plan reload.py reads the fused positions' weighting from
    "unknown position weighting": lambda q: add(
        drop(q, PLAN, G(NS + "positionWeighting")), PLAN, G(NS + "positionWeighting"),
        ox.Literal("loudest")),
    "two position weightings": lambda q: add(
        q, PLAN, G(NS + "positionWeighting"), ox.Literal("confidence")),
    "detector sigma zero": lambda q: add(
        drop(q, PLAN, G(NS + "detectorSigma")), PLAN, G(NS + "detectorSigma"), dbl(0.0)),
    "partner yaw sigma infinite": lambda q: add(
        drop(q, PLAN, G(NS + "partnerYawSigma")), PLAN, G(NS + "partnerYawSigma"),
        dbl(float("inf"))),
    "negative measured range": lambda q: add(
        drop(q, E1, G(NS + "measuredRange")), E1, G(NS + "measuredRange"), dbl(-1.0)),
}
TS = G(f"{H0.value}/track/1")
HISTORY_VIOLATIONS = {
    "two predecessors": lambda q: add(q, H0, G(NS + "hasPredecessor"), G(f"{H1.value}/track/1")),
    "predecessor not a track state": lambda q: add(
        drop(q, H0, G(NS + "hasPredecessor")), H0, G(NS + "hasPredecessor"), H1
    ),
    "track state without timestamp": lambda q: drop(q, TS, G(NS + "timestamp")),
    "two successors of one track state": lambda q: add(q, H1, G(NS + "hasPredecessor"), TS),
    "negative track age": lambda q: add(
        drop(q, H0, G(NS + "trackAge")), H0, G(NS + "trackAge"), dbl(-0.1)
    ),
}
SPARQL_HISTORY_VIOLATIONS = {
    "predecessor not older than the scene": lambda q: add(
        drop(q, TS, G(NS + "timestamp")), TS, G(NS + "timestamp"), dbl(10.0)
    ),
}
SPARQL_VIOLATIONS = {
    "missing perspective for one agent": lambda q: drop(
        drop(q, H0, G(NS + "hasPerspective"), view(H0, "p")), view(H0, "p")
    ),
    "observer does not see it": lambda q: add(
        drop(q, view(H0, "p"), G(NS + "visibility")),
        view(H0, "p"),
        G(NS + "visibility"),
        G(NS + "Uncertain"),
    ),
    "visible without a detection": lambda q: add(
        drop(q, view(H1, "p"), G(NS + "visibility")),
        view(H1, "p"),
        G(NS + "visibility"),
        G(NS + "Visible"),
    ),
}


def ghost_quads():
    """The partner claims a car where the ego sees free space: conflictsWithEgoFreeSpace."""
    raw = scene(
        [
            agent("ego", "ego", sensor_range_m=60.0, observations=[obs("e1", 10.0, 0.0)]),
            agent("p", x=40.0, y=4.0, observations=[obs("ghost", 12.0, -10.0)]),
        ],
        scene_id="shapes",
    )
    return build_scene_graph(raw).quads


def test_a_free_space_conflict_names_the_ego_and_conforms():
    quads = ghost_quads()
    conflicts = [q for q in quads if q.predicate == G(NS + "conflictsWithEgoFreeSpace")]
    assert [(q.subject, q.object) for q in conflicts] == [(H1, EGO)]
    trust = {q.subject: float(q.object.value) for q in quads if q.predicate == G(NS + "trust")}
    assert trust[H0] == 1.0 and trust[H1] < 0.5
    assert validate_quads(quads, level="core").conforms


def test_built_scene_conforms_to_all_shapes():
    for quads in (base_quads(), history_quads()):
        for level in ("core", "full"):
            report = validate_quads(quads, level)
            assert report.conforms, report.to_dict()


def test_the_history_fixture_has_a_temporal_link():
    hp = [q for q in history_quads() if q.predicate == G(NS + "hasPredecessor")]
    assert [(q.subject, q.object) for q in hp] == [(H0, TS)]


def test_detections_and_cavs_carry_their_rank_in_the_scene():
    index = {q.subject.value.rsplit("/", 1)[-1]: int(q.object.value)
             for q in base_quads() if q.predicate == G(NS + "index")
             and "/plan/" not in q.subject.value}
    assert index == {"ego": 0, "p": 1, "e1": 0, "e2": 1, "p1": 2, "p2": 3}


@pytest.mark.parametrize("name", sorted(HISTORY_VIOLATIONS))
def test_temporal_link_violations_are_found(name):
    assert not validate_quads(HISTORY_VIOLATIONS[name](history_quads()), "core").conforms


@pytest.mark.parametrize("name", sorted(SPARQL_HISTORY_VIOLATIONS))
def test_temporal_order_violations_are_found(name):
    quads = SPARQL_HISTORY_VIOLATIONS[name](history_quads())
    assert validate_quads(quads, "core").conforms  # only SHACL-SPARQL can compare the times
    assert not validate_quads(quads, "full").conforms


@pytest.mark.parametrize("name", sorted(VIOLATIONS))
def test_core_shape_violations_are_found(name):
    report = validate_quads(VIOLATIONS[name](base_quads()), "core")
    assert not report.conforms
    assert report.violations


@pytest.mark.parametrize("name", sorted(SPARQL_VIOLATIONS))
def test_sparql_shape_violations_are_found(name):
    quads = SPARQL_VIOLATIONS[name](base_quads())
    assert validate_quads(quads, "full").violations
    assert not validate_quads(quads, "full").conforms


def test_report_is_typed_and_serializable():
    report = validate_quads(VIOLATIONS["confidence above 1"](base_quads()), "core")
    d = report.to_dict()
    assert d["violation_count"] == len(report.violations) >= 1
    assert any(v["focus"].endswith("/obs/e1") for v in d["violations"])
    assert "ValidationReport" in report.to_turtle()
