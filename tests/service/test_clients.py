"""Real clients against a server on a socket: SPARQLWrapper and rdflib's SPARQLStore."""

from __future__ import annotations

import httpx
import rdflib
from rdflib.plugins.stores.sparqlstore import SPARQLStore
from SPARQLWrapper import JSON, POST, TURTLE, SPARQLWrapper

from gmark_rdf.pipeline import build_scene_graph
from gmark_rdf.rdf import iri

from .conftest import ThreadServer
from .scenes import make_scene


def _post(server: ThreadServer, sid: str, objects: int) -> int:
    r = httpx.post(server.url + "/kg", json=make_scene(sid, objects=objects), trust_env=False)
    assert r.status_code == 201, r.text
    return int(r.json()["counts"]["triples"])


def test_sparqlwrapper_select_and_construct(live_server: ThreadServer) -> None:
    n = _post(live_server, "wrap/1", 5)
    sw = SPARQLWrapper(live_server.url + "/sparql")
    g = iri.scene_graph_iri("wrap/1")
    sw.setQuery(f"SELECT (COUNT(*) AS ?n) WHERE {{ GRAPH <{g}> {{ ?s ?p ?o }} }}")
    sw.setReturnFormat(JSON)
    rows = sw.queryAndConvert()["results"]["bindings"]  # type: ignore[index]
    assert int(rows[0]["n"]["value"]) == n
    sw.setMethod(POST)
    sw.setQuery(f"CONSTRUCT {{ ?s ?p ?o }} WHERE {{ GRAPH <{g}> {{ ?s ?p ?o }} }}")
    sw.setReturnFormat(TURTLE)
    data = sw.queryAndConvert()
    graph = rdflib.Graph().parse(data=data, format="turtle")
    assert len(graph) == n


def test_rdflib_sparqlstore(live_server: ThreadServer) -> None:
    raw = make_scene("rdflib/1", objects=3)
    _post(live_server, "rdflib/1", 3)
    graph = rdflib.Graph(store=SPARQLStore(live_server.url + "/sparql", returnFormat="json"))
    rows = list(graph.query(
        "SELECT ?id WHERE { GRAPH <" + iri.scene_graph_iri("rdflib/1") + "> "
        "{ ?o <https://w3id.org/gmark/ns#obsId> ?id } } ORDER BY ?id"))
    kg = build_scene_graph(raw).kg
    assert [str(r[0]) for r in rows] == sorted(o.obs_id for o in kg.evidence.observations)
