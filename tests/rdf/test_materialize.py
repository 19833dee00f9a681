"""The N-Triples writer: literal forms, escaping, IRIs that stay in their scene, triple counts."""

import math
import random
import struct

import pyoxigraph as ox
import pytest

from gmark_rdf.kg import build_kg_timed
from gmark_rdf.pipeline import build_scene_graph
from gmark_rdf.rdf import iri
from gmark_rdf.rdf.materialize import SceneText, dbl, string, text_quads, to_text
from gmark_rdf.rdf.store import OxigraphStore
from gmark_rdf.scene import parse_scene
from tests.conftest import random_scene

XSD_DOUBLE = "http://www.w3.org/2001/XMLSchema#double"


def parsed_double(lexical: str) -> ox.Literal:
    (triple,) = ox.parse(f"<http://s> <http://p> {lexical} .", format=ox.RdfFormat.N_TRIPLES)
    return triple.object


def test_doubles_are_written_as_oxigraph_writes_them():
    rnd = random.Random(0)
    values = [0.0, -0.0, 1.0, 3.0, 1.5, -2.25, 0.1 + 0.2, 1e-5, 1e-300, 5e-324, 1e16, 1e300,
              1.7976931348623157e308, 12345678901234567.0, math.inf, -math.inf, math.nan]
    values += [rnd.uniform(-300, 300) for _ in range(2000)]
    values += [struct.unpack("d", struct.pack("Q", rnd.getrandbits(64)))[0] for _ in range(2000)]
    for v in values:
        lit = parsed_double(dbl(v))
        want = ox.Literal(v)
        assert (lit.value, lit.datatype) == (want.value, want.datatype), v


@pytest.mark.parametrize("text", ['say "hi"', "back\\slash", "new\nline\ttab\r", "\x00\x01\x7f",
                                  "é ü 漢字 😀", "\u2028", "", "'single'"])
def test_strings_round_trip(text):
    (triple,) = ox.parse(f"<http://s> <http://p> {string(text)} .",
                         format=ox.RdfFormat.N_TRIPLES)
    assert triple.object == ox.Literal(text)


def odd_ids_scene():
    raw = random_scene(5, 2, 6)
    raw["scene_id"] = ".."
    raw["agents"][1]["agent_id"] = "."
    for k, o in enumerate(raw["agents"][1]["observations"]):
        o["obs_id"] = ['"quoted"', "..", "a b", "x/y", "ünï", "%41"][k % 6] + str(k)
    return raw


def test_every_iri_stays_inside_its_scene_even_for_dot_ids():
    sg = build_scene_graph(odd_ids_scene())
    graph = iri.scene_graph_iri("..")
    assert graph == iri.BASE + "%2E%2E"
    subjects = {q.subject.value for q in sg.quads} - {graph}
    assert subjects and all(s.startswith(graph + "/") for s in subjects)
    assert iri.agent_iri("..", ".") in subjects
    ids = {q.object.value for q in sg.quads if q.predicate.value.endswith("#obsId")}
    assert '"quoted"0' in ids and "a b2" in ids
    assert iri.scene_id_from_graph_iri(graph) == ".."


@pytest.mark.parametrize("seed", range(6))
def test_triple_count_and_one_graph(seed):
    kg, _ = build_kg_timed(parse_scene(random_scene(seed, 1 + seed % 4, 10 + 5 * seed)))
    text = to_text(kg)
    quads = text_quads(text)
    assert text.triples == len(quads) == len(set(quads))
    assert {q.graph_name for q in quads} == {ox.NamedNode(text.graph)}
    turtle = list(ox.parse(text.turtle(), format=ox.RdfFormat.TURTLE))
    assert {t.triple for t in turtle} == {q.triple for q in quads}


@pytest.mark.parametrize("raw", [random_scene(3, 3, 12), odd_ids_scene()], ids=["random", "odd"])
def test_the_text_is_strict_n_triples_so_loading_it_leniently_is_safe(raw):
    text = to_text(build_kg_timed(parse_scene(raw))[0])
    strict = {q.triple for q in ox.parse(text.ntriples(), format=ox.RdfFormat.N_TRIPLES)}
    store = ox.Store()
    text.load_into(store)  # lenient: no IRI or literal validation
    loaded = list(store)
    assert {q.graph_name for q in loaded} == {ox.NamedNode(text.graph)}
    assert {q.triple for q in loaded} == strict and len(strict) == text.triples


def test_replace_update_swaps_the_graph_in_one_update():
    a = build_scene_graph(random_scene(1))
    raw = random_scene(2)
    raw["scene_id"] = a.scene.scene_id
    b = build_scene_graph(raw)
    store = OxigraphStore()
    store.put_scene(a.scene.scene_id, a.text)
    store.store.update(b.text.replace_update())
    assert set(store.scene_quads(a.scene.scene_id)) == set(b.quads)


def test_from_quads_needs_one_named_graph():
    quads = build_scene_graph(random_scene(1)).quads
    with pytest.raises(ValueError):
        SceneText.from_quads([*quads, ox.Quad(quads[0].subject, quads[0].predicate,
                                              quads[0].object, ox.NamedNode("http://other"))])
    with pytest.raises(ValueError):
        SceneText.from_quads([ox.Quad(q.subject, q.predicate, q.object) for q in quads])
    again = SceneText.from_quads(quads)
    assert set(text_quads(again)) == set(quads) and again.triples == len(quads)
