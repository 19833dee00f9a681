"""The viewer's JSON and pages without a browser: ``/kg/{id}/overview`` against the scene
and the traces, ``/view`` ordering and paging, the ``/sparql`` page for browsers only, the
static assets (the browser itself: ``test_view_browser.py``)."""

from __future__ import annotations

import json
import re
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from gmark_rdf.rdf.sparql import load_query
from gmark_rdf.resources import resource_dir
from gmark_rdf.scene.random import random_scene
from gmark_rdf.service import pages

from .scenes import make_scene

BROWSER = "text/html,application/xhtml+xml,application/xml;q=0.9,*/*;q=0.8"
STATUS = {"EgoOnly": "ego-only", "PartnerOnly": "partner-only", "Cooperative": "cooperative"}


def post(client: TestClient, raw: dict[str, Any]) -> str:
    r = client.post("/kg", json=raw)
    assert r.status_code == 201, r.text
    return str(r.json()["scene_id"])


def config_of(page: str) -> dict[str, Any]:
    m = re.search(r'<script type="application/json" id="gmark-config">(.*?)</script>', page,
                  re.S)
    assert m is not None
    return dict(json.loads(m.group(1)))


def test_overview_states_what_the_scene_and_the_traces_state(client: TestClient) -> None:
    raw = random_scene(3, 3, 12)
    sid = post(client, raw)
    ov = client.get(f"/kg/{sid}/overview").json()
    assert ov["scene_id"] == sid and ov["ego"] == "ego" and ov["timestamp_s"] == raw["timestamp_s"]
    given = {a["agent_id"]: a for a in raw["agents"]}
    assert [a["id"] for a in ov["agents"]] == ["ego", *sorted(set(given) - {"ego"})]
    for a in ov["agents"]:
        src = given[a["id"]]
        assert (a["x_m"], a["y_m"], a["yaw_rad"]) == pytest.approx(
            (src["pose"]["x_m"], src["pose"]["y_m"], src["pose"]["yaw_rad"]), abs=1e-3)
        assert np.allclose(a["planned_trajectory"], src["planned_trajectory"], atol=1e-3)
        assert a["role"] == src["role"] and a["velocity_mps"] == pytest.approx(
            src["velocity_mps"], abs=1e-3)
    assert len(ov["hypotheses"]) > 8 and {h["candidate"] for h in ov["hypotheses"]} == {
        True, False}
    for h in ov["hypotheses"]:
        t = client.get(f"/kg/{sid}/hypotheses/{h['id']}").json()
        assert h["iri"] == t["hypothesis"] and h["class"] == t["class"]
        assert h["supporting_agents"] == t["supporting_agents"]
        assert h["visibility"] == t["visibility"]
        assert (h["confidence"], h["uncertainty"], h["disagreement"]) == (
            t["confidence"], t["uncertainty"], t["disagreement"])
        status = next(r["object"] for r in t["relations"] if r["predicate"] == "evidenceStatus")
        assert h["status"] == STATUS[status.rsplit("#", 1)[1]]
        assert h["candidate"] == ("CandidateHypothesis" in t["types"])
        related = {(r["predicate"], r["object"].rsplit("/", 1)[-1]) for r in t["relations"]}
        for agent, names in h["relations"].items():
            for name in names:  # planning relations point at the agent's plan node
                assert (name, "plan" if name in ("nearTrajectory", "pathRelevant") else agent) \
                    in related


def test_overview_of_a_missing_scene_is_404(client: TestClient) -> None:
    r = client.get("/kg/nope/overview")
    assert r.status_code == 404 and "no scene 'nope'" in r.json()["detail"]


def test_view_lists_newest_first_and_pages(client: TestClient) -> None:
    for sid, t in (("b", 5.0), ("a", 20.0), ("c", 20.0)):
        raw = make_scene(sid, objects=3)
        raw["timestamp_s"] = t
        post(client, raw)
    listing = client.get("/view", headers={"Accept": "application/json"}).json()
    assert [s["scene_id"] for s in listing["scenes"]] == ["a", "c", "b"]
    assert listing["total"] == 3 and listing["scenes"][0]["agents"] == 2
    assert listing["scenes"][0]["hypotheses"] == len(
        client.get("/kg/a/overview").json()["hypotheses"])
    first = client.get("/view", params={"limit": 2}, headers={"Accept": BROWSER})
    assert first.status_code == 200 and first.headers["content-type"].startswith("text/html")
    assert "Content-Security-Policy" in first.headers
    assert re.findall(r'<a href="/view/(\w)">', first.text) == ["a", "c"]
    assert 'rel="next" href="/view?offset=2&amp;limit=2"' in first.text
    assert 'rel="prev"' not in first.text
    second = client.get("/view", params={"offset": 2, "limit": 2}).text
    assert re.findall(r'<a href="/view/(\w)">', second) == ["b"] and 'rel="prev"' in second
    assert client.get("/view", params={"limit": 0}).status_code == 422


def test_empty_store_says_how_to_add_a_scene(client: TestClient) -> None:
    assert "No scenes stored yet: POST one to /kg" in client.get("/view").text


def test_view_page_of_a_scene_and_of_a_missing_one(client: TestClient) -> None:
    sid = post(client, make_scene("runs/day-1:3"))
    page = client.get("/view/runs/day-1:3")
    assert page.status_code == 200
    assert config_of(page.text) == {"scene_id": sid, "api": "/kg/runs/day-1:3",
                                    "tasks": [f"q{k}" for k in range(1, 10)]}
    assert "script-src 'self'" in page.headers["Content-Security-Policy"]
    assert "http://" not in page.text.replace("http://www.w3.org/2000/svg", "")
    missing = client.get("/view/nope")
    assert missing.status_code == 404 and "No scene &#x27;nope&#x27;" in missing.text


def test_config_block_cannot_close_its_script() -> None:
    text = pages.json_block({"q": "</script><script>alert(1)</script> & <!--"})
    assert "<" not in text and ">" not in text and json.loads(text)["q"].startswith("</script>")


def test_sparql_page_for_browsers_protocol_for_everyone_else(client: TestClient) -> None:
    page = client.get("/sparql", headers={"Accept": BROWSER})
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    cfg = config_of(page.text)
    names = sorted(p.stem for p in resource_dir("queries").glob("*.rq"))
    assert [e["name"] for e in cfg["examples"]] == names
    assert next(e for e in cfg["examples"] if e["name"] == "support")["query"] == \
        load_query("support")
    assert cfg["prefixes"]["gmark"] == "https://w3id.org/gmark/ns#" and cfg["query"] is None
    assert cfg["default_example"] == "support"
    with_query = config_of(client.get("/sparql", params={"query": "ASK {}"},
                                      headers={"Accept": "text/html"}).text)
    assert with_query["query"] == "ASK {}"
    # everything else is the SPARQL Protocol as before
    for accept in (None, "*/*", "application/sparql-results+json", "text/*"):
        headers = {"Accept": accept} if accept else {}
        r = client.get("/sparql", headers=headers)
        assert r.status_code == 422 and r.json()["problems"][0]["pointer"] == "/query/query"
        r = client.get("/sparql", params={"query": "SELECT * WHERE {}"}, headers=headers)
        assert r.status_code == 200 and not r.headers["content-type"].startswith("text/html")
    assert client.get("/sparql", params={"query": "ASK {}"},
                      headers={"Accept": "text/html;q=0.5, application/json"}).json() == {
        "head": {}, "boolean": True}


def test_pages_assets_are_served(client: TestClient) -> None:
    for path, kind in (("/static/view.js", "javascript"), ("/static/query.js", "javascript"),
                       ("/static/gmark.css", "text/css"),
                       ("/static/vendor/yasgui.min.js", "javascript"),
                       ("/static/vendor/yasgui.min.css", "text/css")):
        r = client.get(path)
        assert r.status_code == 200 and kind in r.headers["content-type"], path
    assert client.get("/static/../pyproject.toml").status_code == 404


def test_sparql_page_says_when_yasgui_was_not_built(client: TestClient,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(pages, "VENDOR_FILES", ("vendor/not-built.js",))
    r = client.get("/sparql", headers={"Accept": BROWSER})
    assert r.status_code == 503 and "pip install -e ." in r.text and "npm" in r.text
