"""The API contract, run against every backend (memory, disk, remote oxigraph)."""

from __future__ import annotations

import csv
import io
import json
import threading
from typing import Any

import pyoxigraph as ox
import pytest
from fastapi.testclient import TestClient

from gmark_rdf.heads.retrieval import answer_from_kg
from gmark_rdf.pipeline import build_scene_graph
from gmark_rdf.rdf import iri
from gmark_rdf.rdf.shacl import resolve_engine

from .scenes import make_scene

GMARK = "https://w3id.org/gmark/ns#"

PROBLEM = "application/problem+json"


def post(client: TestClient, raw: dict[str, Any], query: str = "") -> dict[str, Any]:
    r = client.post("/kg" + query, json=raw)
    assert r.status_code == 201, r.text
    return r.json()  # type: ignore[no-any-return]


def nt_count(client: TestClient, scene_id: str) -> int:
    r = client.get(f"/kg/{scene_id}", headers={"Accept": "application/n-triples"})
    assert r.status_code == 200, r.text
    return len(list(ox.parse(r.content, format=ox.RdfFormat.N_TRIPLES)))


def sparql_json(client: TestClient, query: str) -> list[dict[str, Any]]:
    r = client.get("/sparql", params={"query": query})
    assert r.status_code == 200, r.text
    return r.json()["results"]["bindings"]  # type: ignore[no-any-return]


def test_post_stores_and_reports(client: TestClient) -> None:
    raw = make_scene("town/01:a", objects=6)
    expected = build_scene_graph(raw).counts()
    r = client.post("/kg", json=raw)
    assert r.status_code == 201
    assert r.headers["location"] == "/kg/town/01:a"
    body = r.json()
    assert body["counts"] == expected
    assert body["validation"] == {"conforms": True, "level": "core", "violation_count": 0,
                                  "engine": resolve_engine("auto")}
    assert body["replaced"] is False
    assert "validate_ms" in body["timings_ms"]
    assert nt_count(client, "town/01:a") == expected["triples"]
    g = iri.scene_graph_iri("town/01:a")
    rows = sparql_json(client, f"SELECT (COUNT(*) AS ?n) WHERE {{ GRAPH <{g}> {{ ?s ?p ?o }} }}")
    assert int(rows[0]["n"]["value"]) == expected["triples"]


def test_validate_false_skips_validation(client: TestClient) -> None:
    body = post(client, make_scene("s1"), "?validate=false")
    assert body["validation"] is None and "validate_ms" not in body["timings_ms"]


def test_repost_replaces_atomically(client: TestClient) -> None:
    post(client, make_scene("s1", objects=9))
    small = make_scene("s1", objects=2)
    body = post(client, small)
    assert body["replaced"] is True
    assert nt_count(client, "s1") == build_scene_graph(small).counts()["triples"]
    assert client.get("/kg").json()["scenes"] == ["s1"]


def test_bad_scene_is_422_with_problems_and_not_stored(client: TestClient) -> None:
    raw = make_scene("bad")
    raw["agents"][0]["observations"][0]["confidence"] = 1.5
    r = client.post("/kg", json=raw)
    assert r.status_code == 422
    assert r.headers["content-type"].startswith(PROBLEM)
    p = r.json()
    assert p["status"] == 422 and p["type"].endswith("/scene-contract")
    assert any(x["pointer"] == "/agents/0/observations/0/confidence" for x in p["problems"])
    assert client.get("/kg/bad").status_code == 404
    assert client.get("/kg").json()["total"] == 0


def test_not_json_is_422_problem(client: TestClient) -> None:
    r = client.post("/kg", content=b"{not json", headers={"Content-Type": "application/json"})
    assert r.status_code == 422 and r.headers["content-type"].startswith(PROBLEM)
    assert r.json()["problems"][0]["pointer"] == "/"
    # an integer past Python's 4300-digit limit, and one past a double's range: named problems
    huge = json.dumps(make_scene("h")).replace('"x_m": ', '"x_m": 1' + "0" * 5000 + ", \"z\": ", 1)
    r = client.post("/kg", content=huge, headers={"Content-Type": "application/json"})
    assert r.status_code == 422 and "invalid JSON" in r.json()["problems"][0]["found"]
    raw = make_scene("h")
    raw["agents"][0]["observations"][0]["x_m"] = 10**400
    r = client.post("/kg", content=json.dumps(raw), headers={"Content-Type": "application/json"})
    assert r.status_code == 422
    assert r.json()["problems"][0]["pointer"] == "/agents/0/observations/0/x_m"
    assert client.get("/kg").json()["total"] == 0


def test_json_nested_too_deeply_and_an_id_with_a_line_break_are_422(client: TestClient) -> None:
    from gmark_rdf.comm.envelope import MEDIA_TYPE

    deep = "[" * 100_000 + "]" * 100_000  # a RecursionError in the decoder was a 500
    for content_type in ("application/json", MEDIA_TYPE):
        r = client.post("/kg", content=deep, headers={"Content-Type": content_type})
        assert r.status_code == 422 and r.headers["content-type"].startswith(PROBLEM)
        assert r.json()["problems"][0]["pointer"] == "/"
    raw = make_scene("ok-id")
    raw["scene_id"] = "ok-id\n"  # was stored, then no URL could reach or delete it
    r = client.post("/kg", content=json.dumps(raw), headers={"Content-Type": "application/json"})
    assert r.status_code == 422 and r.json()["problems"][0]["pointer"] == "/scene_id"
    assert client.get("/kg").json()["total"] == 0


def test_the_body_must_be_sent_as_json_and_may_start_with_a_bom(client: TestClient) -> None:
    body = json.dumps(make_scene("bom")).encode()
    r = client.post("/kg", content=body, headers={"Content-Type": "text/plain"})
    assert r.status_code == 415 and r.headers["content-type"].startswith(PROBLEM)
    assert "application/json" in r.json()["detail"]
    r = client.post("/kg", content=b"\xef\xbb\xbf" + body,
                    headers={"Content-Type": "application/json; charset=utf-8"})
    assert r.status_code == 201, r.text


@pytest.mark.parametrize(("accept", "fmt", "media"), [
    ("text/turtle", ox.RdfFormat.TURTLE, "text/turtle"),
    ("application/trig", ox.RdfFormat.TRIG, "application/trig"),
    ("application/n-triples", ox.RdfFormat.N_TRIPLES, "application/n-triples"),
    ("application/ld+json", ox.RdfFormat.JSON_LD, "application/ld+json"),
    ("*/*", ox.RdfFormat.TURTLE, "text/turtle"),
])
def test_get_scene_negotiates(client: TestClient, accept: str, fmt: ox.RdfFormat,
                              media: str) -> None:
    raw = make_scene("neg", objects=3)
    post(client, raw)
    r = client.get("/kg/neg", headers={"Accept": accept})
    assert r.status_code == 200 and r.headers["content-type"].startswith(media)
    parsed = {q.triple if isinstance(q, ox.Quad) else q for q in ox.parse(r.content, format=fmt)}
    assert parsed == {q.triple for q in build_scene_graph(raw).quads}


def test_get_scene_406_and_404(client: TestClient) -> None:
    post(client, make_scene("s"))
    r = client.get("/kg/s", headers={"Accept": "application/rdf+xml"})
    assert r.status_code == 406 and r.json()["status"] == 406
    r = client.get("/kg/nope")
    assert r.status_code == 404 and r.headers["content-type"].startswith(PROBLEM)


def test_delete(client: TestClient) -> None:
    post(client, make_scene("a/b"))
    assert client.delete("/kg/a/b").status_code == 204
    assert client.get("/kg/a/b").status_code == 404
    assert client.delete("/kg/a/b").status_code == 404


def test_list_is_paged(client: TestClient) -> None:
    for sid in ("c", "a", "b"):
        post(client, make_scene(sid), "?validate=false")
    page = client.get("/kg", params={"offset": 1, "limit": 1}).json()
    assert page == {"total": 3, "offset": 1, "limit": 1, "scenes": ["b"]}
    assert client.get("/kg", params={"limit": 0}).status_code == 422


def test_validation_report(client: TestClient) -> None:
    post(client, make_scene("v"))
    r = client.get("/kg/v/validation")
    assert r.status_code == 200 and r.json()["conforms"] is True
    r = client.get("/kg/v/validation", headers={"Accept": "text/turtle"})
    assert r.status_code == 200 and "sh:conforms true" in r.text
    assert client.get("/kg/missing/validation").status_code == 404


def test_validation_report_sees_a_broken_graph(client: TestClient) -> None:
    post(client, make_scene("v", objects=3))
    obs = iri.observation_iri("v", "ego/0")
    g = iri.scene_graph_iri("v")
    update = (f"DELETE WHERE {{ GRAPH <{g}> {{ <{obs}> <http://www.w3.org/ns/prov#wasAttributedTo>"
              " ?a } }")
    r = client.post("/sparql", content=update, headers={
        "Content-Type": "application/sparql-update", "Authorization": "Bearer s3cret"})
    assert r.status_code == 204, r.text
    report = client.get("/kg/v/validation").json()
    assert report["conforms"] is False
    assert any(v["focus"] == obs for v in report["violations"])


def test_sparql_dataset_parameters_are_refused_and_updates_sent_as_queries_explained(
        client: TestClient) -> None:
    q = "SELECT * WHERE { GRAPH ?g { ?s ?p ?o } } LIMIT 1"
    for params in ({"query": q, "default-graph-uri": "urn:a"},
                   {"query": q, "named-graph-uri": "urn:a"}):
        r = client.get("/sparql", params=params)
        assert r.status_code == 400 and "not supported" in r.json()["detail"], r.text
    r = client.post("/sparql", data={"query": q, "named-graph-uri": "urn:a"})
    assert r.status_code == 400 and "named-graph-uri" in r.json()["detail"]
    r = client.get("/sparql", params={"query": "DROP ALL"})
    assert r.status_code == 400 and "application/sparql-update" in r.json()["detail"]


def test_answers_from_a_graph_an_update_broke_are_409_not_500(client: TestClient) -> None:
    post(client, make_scene("m", objects=4))
    g, h = iri.scene_graph_iri("m"), iri.hypothesis_iri("m", "h0")
    bare = iri.scene_graph_iri("bare")
    for update in (f'INSERT DATA {{ GRAPH <{g}> {{ <{h}> <{GMARK}x> "abc" }} }}',
                   f"INSERT DATA {{ GRAPH <{bare}> {{ <urn:a> <urn:b> 1 }} }}"):
        r = client.post("/sparql", content=update, headers={
            "Content-Type": "application/sparql-update", "Authorization": "Bearer s3cret"})
        assert r.status_code == 204, r.text
    codes = {t: client.get(f"/kg/m/answers/{t}") for t in ("q1", "q2", "q3", "q4")}
    # every task reads the scene's boxes (the candidates), h0's broken x among them
    assert {r.status_code for r in codes.values()} == {409}
    bad = next(r.json() for r in codes.values() if r.status_code == 409)
    assert bad["type"].endswith("/stored-graph-invalid") and "validation" in bad["detail"]
    r = client.get("/kg/bare/answers/q1", params={"asker": "ego"})
    assert r.status_code == 404 and "not a gmark scene graph" in r.json()["detail"]


def test_the_viewer_and_trace_of_a_graph_an_update_broke_are_409_not_500(
    client: TestClient,
) -> None:
    post(client, make_scene("v", objects=4))
    g = iri.scene_graph_iri("v")

    def update(text: str) -> None:
        r = client.post("/sparql", content=text, headers={
            "Content-Type": "application/sparql-update", "Authorization": "Bearer s3cret"})
        assert r.status_code == 204, r.text

    update(f"DELETE {{ GRAPH <{g}> {{ ?h <{GMARK}confidence> ?c }} }} "
           f"INSERT {{ GRAPH <{g}> {{ ?h <{GMARK}confidence> \"abc\" }} }} "
           f"WHERE {{ GRAPH <{g}> {{ ?h <{GMARK}confidence> ?c }} }}")
    for path in ("/kg/v/overview", "/kg/v/hypotheses/h0"):
        r = client.get(path)  # float("abc") was a 500
        assert r.status_code == 409, (path, r.text)
        assert r.json()["type"].endswith("/stored-graph-invalid")
        assert "validation" in r.json()["detail"]
    update(f"DELETE {{ GRAPH <{g}> {{ ?a <{GMARK}agentId> ?id }} }} "
           f"WHERE {{ GRAPH <{g}> {{ ?a <{GMARK}agentId> ?id }} }}")
    for path in ("/kg/v/answers/q4", "/kg/v/overview"):  # were 404 "no scene" and 200, ego null
        r = client.get(path)
        assert r.status_code == 409, (path, r.text)
        assert "ego vehicle" in r.json()["detail"] or "gmark model" in r.json()["detail"]
    update(f"CLEAR GRAPH <{g}>")  # was listed by GET /kg while its pages said "no scene"
    assert "v" not in client.get("/kg").json()["scenes"]  # an emptied graph is no scene
    for path in ("/kg/v", "/kg/v/answers/q1", "/kg/v/overview", "/kg/v/validation"):
        assert client.get(path).status_code == 404, path
    assert post(client, make_scene("v", objects=2))  # the id can be posted again
    assert client.get("/kg/v/overview").status_code == 200


def test_ask_has_no_csv_form(client: TestClient) -> None:
    ask = {"query": "ASK { GRAPH ?g { ?s ?p ?o } }"}
    r = client.get("/sparql", params=ask, headers={"Accept": "text/csv"})
    assert r.status_code == 406 and "boolean" in r.json()["detail"]
    r = client.get("/sparql", params=ask, headers={"Accept": "text/csv, */*;q=0.1"})
    assert r.status_code == 200 and r.json() == {"head": {}, "boolean": False}


def test_an_update_that_fails_on_the_data_is_400_and_changes_nothing(client: TestClient) -> None:
    post(client, make_scene("u", objects=3))
    before = client.get("/kg/u", headers={"Accept": "application/n-triples"}).text
    g = iri.scene_graph_iri("u")
    update = f"DROP GRAPH <{g}> ; CLEAR GRAPH <urn:no-such-graph>"
    r = client.post("/sparql", content=update, headers={
        "Content-Type": "application/sparql-update", "Authorization": "Bearer s3cret"})
    assert r.status_code == 400 and r.json()["type"].endswith("/query-refused"), r.text
    assert "does not exist" in r.json()["detail"]
    assert client.get("/kg/u", headers={"Accept": "application/n-triples"}).text == before


@pytest.mark.parametrize("task", ["q1", "q2", "q3", "q4"])
def test_answers_match_in_memory_head(client: TestClient, task: str) -> None:
    raw = make_scene("ans", objects=6, seed=3)
    post(client, raw)
    expected = answer_from_kg(build_scene_graph(raw).kg, task, "ego").to_dict()
    r = client.get(f"/kg/ans/answers/{task}", params={"asker": "ego", "heads": "rules"})
    assert r.status_code == 200
    assert r.json() == expected
    # default asker: the ego
    assert client.get(f"/kg/ans/answers/{task}", params={"heads": "rules"}).json() == expected


def test_post_with_answers(client: TestClient) -> None:
    raw = make_scene("pa", objects=6)
    body = post(client, raw, "?answers=q4,q1&asker=cav1&heads=rules")
    kg = build_scene_graph(raw).kg
    assert body["answers"] == [answer_from_kg(kg, t, "cav1").to_dict() for t in ("q4", "q1")]
    assert body["answers"][0]["objects"], "the partner should be aware of some objects"
    graph = iri.scene_graph_iri("pa")
    assert all(o["iri"].startswith(graph) for o in body["answers"][0]["objects"])


def test_answer_errors(client: TestClient) -> None:
    post(client, make_scene("e"))
    r = client.get("/kg/e/answers/q10")
    assert r.status_code == 404 and "q1, q2, q3, q4, q5, q6, q7, q8, q9" in r.json()["detail"]
    r = client.get("/kg/e/answers/q1", params={"asker": "ghost"})
    assert r.status_code == 400 and r.json()["problems"][0]["pointer"] == "/asker"
    assert client.get("/kg/none/answers/q1").status_code == 404
    assert client.post("/kg?answers=q1,zz", json=make_scene("e2")).status_code == 400


def test_hypothesis_trace(client: TestClient) -> None:
    raw = make_scene("tr", objects=3, seed=1)
    post(client, raw)
    kg = build_scene_graph(raw).kg
    coop = [k for k in range(len(kg.hypotheses)) if kg.cooperative[k]]
    assert coop
    k = coop[0]
    r = client.get(f"/kg/tr/hypotheses/{iri.hyp_id(k)}")
    assert r.status_code == 200, r.text
    t = r.json()
    ev = kg.evidence
    want_obs = sorted(ev.observations[m].obs_id for m in kg.hypotheses.support[k])
    assert [o["obs_id"] for o in t["observations"]] == want_obs
    assert t["supporting_agents"] == ["cav1", "ego"]
    assert t["visibility"]["ego"]["visibility"] == "visible"
    assert t["visibility"]["cav1"]["visibility"] == "visible"
    assert t["confidence"] == pytest.approx(float(kg.hypotheses.confidence[k]))
    assert t["uncertainty"] == pytest.approx(float(kg.uncertainty[k]))
    assert t["disagreement"] == pytest.approx(float(kg.disagreement[k]))
    assert {"predicate": "objectClass", "object": "https://w3id.org/gmark/ns#Car"} in t["relations"]
    assert client.get("/kg/tr/hypotheses/h99").status_code == 404


def test_trace_shows_a_ghost_in_the_egos_free_space(client: TestClient) -> None:
    raw = {
        "version": 1, "scene_id": "ghost", "timestamp_s": 1.0, "coordinates": "ego",
        "agents": [
            {"agent_id": "ego", "role": "ego", "pose": {"x_m": 0, "y_m": 0, "yaw_rad": 0},
             "sensor_range_m": 60.0, "observations": []},
            {"agent_id": "p", "role": "partner", "pose": {"x_m": 40, "y_m": 4, "yaw_rad": 0},
             "observations": [{"obs_id": "g", "class": "car", "x_m": 12.0, "y_m": -10.0,
                               "confidence": 0.9}]},
        ],
    }
    post(client, raw)
    t = client.get("/kg/ghost/hypotheses/h0").json()
    assert t["conflicts_with_ego_free_space"] is True
    assert 0.0 < t["trust"] < 0.5
    assert {"predicate": "conflictsWithEgoFreeSpace",
            "object": "https://w3id.org/gmark/scene/ghost/agent/ego"} in t["relations"]


# ---------------------------------------------------------------- /sparql

COUNT_Q = "SELECT ?g (COUNT(*) AS ?n) WHERE { GRAPH ?g { ?s ?p ?o } } GROUP BY ?g ORDER BY ?g"


def test_sparql_get_post_form_and_body_agree(client: TestClient) -> None:
    for sid in ("x", "y"):
        post(client, make_scene(sid, objects=2 if sid == "x" else 5))
    want = [[iri.scene_graph_iri(s), str(build_scene_graph(make_scene(s, objects=o)).counts()[
        "triples"])] for s, o in (("x", 2), ("y", 5))]
    get = client.get("/sparql", params={"query": COUNT_Q}).json()
    form = client.post("/sparql", data={"query": COUNT_Q}).json()
    body = client.post("/sparql", content=COUNT_Q,
                       headers={"Content-Type": "application/sparql-query"}).json()
    assert get == form == body
    got = [[b["g"]["value"], b["n"]["value"]] for b in get["results"]["bindings"]]
    assert got == want


def test_sparql_result_formats(client: TestClient) -> None:
    post(client, make_scene("f", objects=2))
    q = ('SELECT ?id WHERE { GRAPH ?g { ?o <https://w3id.org/gmark/ns#obsId> ?id } } '
         "ORDER BY ?id")
    r = client.get("/sparql", params={"query": q}, headers={"Accept": "text/csv"})
    assert r.headers["content-type"].startswith("text/csv")
    assert list(csv.reader(io.StringIO(r.text))) == [["id"], ["cav1/1"], ["ego/0"], ["ego/1"]]
    r = client.get("/sparql", params={"query": q}, headers={"Accept": "text/tab-separated-values"})
    assert r.text.splitlines() == ["?id", '"cav1/1"', '"ego/0"', '"ego/1"']
    r = client.get("/sparql", params={"query": q},
                   headers={"Accept": "application/sparql-results+xml"})
    assert r.headers["content-type"].startswith("application/sparql-results+xml")
    parsed = ox.parse_query_results(r.content, format=ox.QueryResultsFormat.XML)
    assert [s["id"].value for s in parsed] == ["cav1/1", "ego/0", "ego/1"]
    r = client.get("/sparql", params={"query": "ASK { GRAPH ?g { ?s ?p ?o } }"})
    assert r.json()["boolean"] is True
    r = client.get("/sparql", params={"query": q}, headers={"Accept": "text/turtle"})
    assert r.status_code == 406


@pytest.mark.parametrize(("accept", "fmt"), [("text/turtle", ox.RdfFormat.TURTLE),
                                             ("application/n-triples", ox.RdfFormat.N_TRIPLES),
                                             ("application/ld+json", ox.RdfFormat.JSON_LD)])
def test_sparql_construct(client: TestClient, accept: str, fmt: ox.RdfFormat) -> None:
    raw = make_scene("c", objects=2)
    post(client, raw)
    q = "CONSTRUCT { ?s ?p ?o } WHERE { GRAPH ?g { ?s ?p ?o } }"
    r = client.get("/sparql", params={"query": q}, headers={"Accept": accept})
    assert r.status_code == 200 and r.headers["content-type"].startswith(accept)
    got = {x.triple if isinstance(x, ox.Quad) else x for x in ox.parse(r.content, format=fmt)}
    assert got == {q.triple for q in build_scene_graph(raw).quads}


@pytest.mark.parametrize("query", [
    "SELECT * WHERE { SERVICE <http://example.org/sparql> { ?s ?p ?o } }",
    "LOAD <file:///etc/passwd>",
    "SELECT * WHERE { ?s ?p }",
])
def test_sparql_refused(client: TestClient, query: str) -> None:
    r = client.get("/sparql", params={"query": query})
    assert r.status_code == 400 and r.json()["type"].endswith("/query-refused")


def test_sparql_update_needs_token(client: TestClient) -> None:
    post(client, make_scene("u"))
    upd = "DROP GRAPH <" + iri.scene_graph_iri("u") + ">"
    headers = {"Content-Type": "application/sparql-update"}
    assert client.post("/sparql", content=upd, headers=headers).status_code == 401
    r = client.post("/sparql", content=upd, headers={**headers, "Authorization": "Bearer nope"})
    assert r.status_code == 401 and "www-authenticate" in r.headers
    assert client.get("/kg/u").status_code == 200
    r = client.post("/sparql", data={"update": upd}, headers={"Authorization": "Bearer s3cret"})
    assert r.status_code == 204
    assert client.get("/kg/u").status_code == 404
    r = client.post("/sparql", content="LOAD <http://example.org/>",
                    headers={**headers, "Authorization": "Bearer s3cret"})
    assert r.status_code == 400


def test_sparql_update_disabled_without_token(make_client: Any) -> None:
    c = make_client()
    r = c.post("/sparql", content="CLEAR ALL",
               headers={"Content-Type": "application/sparql-update"})
    assert r.status_code == 403


def test_row_cap(make_client: Any) -> None:
    c = make_client(max_result_rows=20)
    post(c, make_scene("r", objects=2))
    r = c.get("/sparql", params={"query": "SELECT * WHERE { GRAPH ?g { ?s ?p ?o } }"})
    assert r.status_code == 422 and r.json()["type"].endswith("/query-limit")
    r = c.get("/sparql", params={"query": "SELECT * WHERE { GRAPH ?g { ?s ?p ?o } } LIMIT 20"})
    assert r.status_code == 200 and len(r.json()["results"]["bindings"]) == 20


def test_time_limit_cuts_off_and_others_are_served(make_client: Any) -> None:
    c = make_client(query_timeout_s=0.5, max_result_rows=10**9)
    post(c, make_scene("slow", objects=9))
    slow = "SELECT * WHERE { GRAPH ?g { ?a ?b ?c . ?d ?e ?f . ?h ?i ?j } }"
    result: dict[str, Any] = {}

    def run() -> None:
        result["r"] = c.get("/sparql", params={"query": slow})

    t = threading.Thread(target=run)
    t.start()
    ok = c.get("/kg/slow/answers/q4")  # served while the slow query runs or after its cut-off
    t.join(timeout=60)
    assert ok.status_code == 200
    r = result["r"]
    assert r.status_code == 422 and r.json()["type"].endswith("/query-limit")
    assert "time limit" in r.json()["detail"]
    assert c.get("/healthz").json()["status"] == "ok"


def test_scene_ids_that_spell_a_sub_resource_or_dots_stay_reachable(client: TestClient) -> None:
    for sid in ("a/b/validation", "a/b/answers/q1", "a/hypotheses/h0", "..", "x/./y"):
        r = client.post("/kg", json=make_scene(sid, objects=2))
        assert r.status_code == 201, r.text
        location = r.headers["location"]
        assert ".." not in location.split("/") and "." not in location.split("/")
        got = client.get(location, headers={"Accept": "application/n-triples"})
        assert got.status_code == 200, (sid, location, got.text)
        assert iri.scene_graph_iri(sid) in got.text
    post(client, make_scene("a/b", objects=2))  # both exist: the sub-resource wins
    assert client.get("/kg/a/b/validation").json()["conforms"] is True


def test_body_cap_413(make_client: Any) -> None:
    c = make_client(max_body_bytes=4096)
    r = c.post("/kg", json=make_scene("big", objects=60))
    assert r.status_code == 413 and r.headers["content-type"].startswith(PROBLEM)
    body = json.dumps(make_scene("big", objects=60)).encode()
    r = c.post("/kg", content=(body[k:k + 1000] for k in range(0, len(body), 1000)),
               headers={"Content-Type": "application/json"})  # chunked: no Content-Length
    assert r.status_code == 413 and r.headers["content-type"].startswith(PROBLEM)
    assert c.get("/kg").json()["total"] == 0


def test_health_and_metrics(client: TestClient, backend: str) -> None:
    assert client.get("/healthz").json() == {"status": "ok", "backend": backend}
    post(client, make_scene("m1"))
    post(client, make_scene("m1"))
    client.post("/kg", json={"version": 1})
    client.get("/kg/m1/answers/q1")
    text = client.get("/metrics").text
    assert "gmark_scenes_stored 1\n" in text
    assert 'gmark_ingest_total{outcome="stored"} 1' in text
    assert 'gmark_ingest_total{outcome="replaced"} 1' in text
    assert 'gmark_ingest_total{outcome="rejected"} 1' in text
    assert 'gmark_http_requests_total{method="POST",route="/kg",status="201"} 2' in text
    assert ('gmark_http_request_duration_seconds_count{method="GET",'
            'route="/kg/{scene_id:path}/answers/{task}"} 1') in text
    # only the on-disk store is flushed by the service: one flush per acknowledged write here
    flushes = 2 if backend == "disk" else 0
    assert f"gmark_store_flushes_total {flushes}\n" in text


def test_openapi_documents_the_endpoints(client: TestClient) -> None:
    doc = client.get("/openapi.json").json()
    paths = doc["paths"]
    for p in ("/kg", "/kg/{scene_id}", "/kg/{scene_id}/validation",
              "/kg/{scene_id}/answers/{task}", "/kg/{scene_id}/hypotheses/{hyp_id}",
              "/sparql", "/healthz", "/metrics"):
        assert p in paths, p
    body = paths["/kg"]["post"]["requestBody"]["content"]["application/json"]["schema"]
    assert "agents" in body["required"]
    assert json.dumps(doc)  # serializable
