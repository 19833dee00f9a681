import pyoxigraph as ox
import pytest
import rdflib
from rdflib.compare import isomorphic

from gmark_rdf.pipeline import build_scene_graph
from gmark_rdf.rdf import iri
from gmark_rdf.rdf.materialize import SceneText
from gmark_rdf.rdf.shacl import to_rdflib_graph
from gmark_rdf.rdf.store import FORMATS, OxigraphStore, serialize_quads
from tests.conftest import random_scene


@pytest.fixture(params=["memory", "disk"])
def store(request, tmp_path):
    s = OxigraphStore(tmp_path / "store" if request.param == "disk" else None)
    yield s
    s.close()


def test_put_replace_delete(store):
    a = build_scene_graph(random_scene(1))
    n = store.put_scene("rand-1", a.text)
    assert store.has_scene("rand-1") and store.triple_count("rand-1") == n == len(a.quads)
    b_raw = random_scene(2)
    b_raw["scene_id"] = "rand-1"
    b = build_scene_graph(b_raw)
    store.put_scene("rand-1", b.text)
    assert store.triple_count("rand-1") == len(b.quads)
    assert set(store.scene_quads("rand-1")) == set(b.quads)
    store.put_scene("rand-2", build_scene_graph(random_scene(2)).text)
    g3 = ox.NamedNode(iri.scene_graph_iri("rand-3"))
    moved = [ox.Quad(q.subject, q.predicate, q.object, g3) for q in b.quads]
    assert store.put_scene("rand-3", SceneText.from_quads(moved)) == len(moved)  # any quads
    assert set(store.scene_quads("rand-3")) == set(moved)
    assert store.delete_scene("rand-3")
    assert store.scene_ids() == ["rand-1", "rand-2"]
    assert store.delete_scene("rand-1") and not store.delete_scene("rand-1")
    assert store.scene_ids() == ["rand-2"]


def test_text_of_another_scene_graph_is_refused(store):
    text = build_scene_graph(random_scene(1)).text
    with pytest.raises(ValueError):
        store.put_scene("other", text)
    assert store.scene_ids() == []


def test_disk_store_survives_reopen(tmp_path):
    sg = build_scene_graph(random_scene(4))
    s = OxigraphStore(tmp_path / "db")
    s.put_scene("rand-4", sg.text)
    s.close()
    again = OxigraphStore(tmp_path / "db")
    assert again.triple_count("rand-4") == len(sg.quads)


@pytest.mark.parametrize("fmt", sorted(FORMATS))
def test_every_export_format_parses_back_to_the_same_graph(fmt):
    sg = build_scene_graph(random_scene(5))
    data = serialize_quads(sg.quads, fmt)
    back = list(ox.parse(data, format=FORMATS[fmt]))
    original = to_rdflib_graph(sg.quads)
    assert isomorphic(to_rdflib_graph(back), original)


def test_rdflib_reads_turtle_export():
    sg = build_scene_graph(random_scene(6))
    g = rdflib.Graph().parse(data=serialize_quads(sg.quads, "ttl").decode(), format="turtle")
    assert len(g) == len(sg.quads)
