"""Query helpers: restricting a query file to given nodes without assembling user text."""

import pyoxigraph as ox
import pytest

from gmark_rdf.pipeline import build_scene_graph
from gmark_rdf.rdf import iri
from gmark_rdf.rdf.sparql import load_query, with_values
from gmark_rdf.rdf.store import OxigraphStore
from tests.conftest import random_scene


def test_with_values_restricts_the_support_query_to_the_given_hypotheses():
    sg = build_scene_graph(random_scene(3))
    store = OxigraphStore()
    store.put_scene(sg.scene.scene_id, sg.text)
    graph = ox.NamedNode(sg.text.graph)
    everything = store.select(load_query("support"), {"scene": graph})
    some = sorted({r["h"] for r in everything}, key=lambda n: n.value)[:2]
    rows = store.select(with_values(load_query("support"), "h", some), {"scene": graph})
    assert rows and {r["h"] for r in rows} == set(some)
    assert len(rows) == sum(1 for r in everything if r["h"] in some)
    none = store.select(with_values(load_query("support"), "h", []), {"scene": graph})
    assert none == []


def test_with_values_takes_only_variable_names_and_iris():
    with pytest.raises(ValueError):
        with_values("SELECT * WHERE { ?s ?p ?o }", "h } . ?x", [])
    node = ox.NamedNode(iri.hypothesis_iri('a"b', "h0"))
    text = with_values("SELECT * WHERE { ?s ?p ?o }", "s", [node])
    assert str(node) in text and '"' not in text.split("VALUES", 1)[1]
