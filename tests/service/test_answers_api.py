"""``GET /kg/{id}/answers/{task}`` for Q1–Q9 from the stored graph alone, on every backend;
``semantics`` and ``heads``, with and without installed models."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from gmark_rdf.heads.answers import TASKS, answer_tasks, heads_config
from gmark_rdf.kg import build_kg
from gmark_rdf.scene import parse_scene
from gmark_rdf.service import Settings, create_app
from gmark_rdf.sim.synth import synth_scene

from .test_api import post

PROBLEM = "application/problem+json"


def expected(raw: dict[str, Any], asker: str, task: str, semantics: str = "corrected",
             heads: str = "rules", models: Path | None = None) -> dict[str, Any]:
    """The answer computed from the scene JSON itself (the service has only the graph)."""
    cfg = heads_config(semantics, heads, models)
    return answer_tasks(build_kg(parse_scene(raw)), asker, (task,), cfg)[0].to_dict()


def named(raw: dict[str, Any], scene_id: str) -> dict[str, Any]:
    """``raw`` as scene ``scene_id`` (its history frames name it too)."""
    return raw | {"scene_id": scene_id,
                  "history": [f | {"scene_id": scene_id} for f in raw.get("history", [])]}


@pytest.fixture(scope="module")
def three_cav_scene() -> dict[str, Any]:
    return named(synth_scene(agents=3, seed=5, history=4), "town/ans:3")


def test_q1_q9_for_every_asker_equal_the_answers_from_the_scene(
        make_client: Any, three_cav_scene: dict[str, Any], tmp_path: Path) -> None:
    client = make_client(models_dir=tmp_path)  # no models: the rule heads by default
    raw = three_cav_scene
    post(client, raw)
    for asker in ("ego", "cav1", "cav2"):
        for task in TASKS:
            r = client.get(f"/kg/{raw['scene_id']}/answers/{task}", params={"asker": asker})
            assert r.status_code == 200, r.text
            body = r.json()
            assert body == expected(raw, asker, task), (asker, task)
            assert body["heads"] == "rules" and body["semantics"] == "corrected"
    q9 = client.get(f"/kg/{raw['scene_id']}/answers/q9").json()  # the default asker: the ego
    assert q9 == expected(raw, "ego", "q9") and len(q9["waypoints"]) == 6


def test_official_semantics_and_the_task_fields(make_client: Any,
                                                three_cav_scene: dict[str, Any],
                                                tmp_path: Path) -> None:
    client = make_client(models_dir=tmp_path)  # no models: the rule heads by default
    raw = three_cav_scene
    post(client, raw)
    sid = raw["scene_id"]
    for task in ("q2", "q5", "q7"):
        r = client.get(f"/kg/{sid}/answers/{task}", params={"semantics": "official"})
        assert r.json() == expected(raw, "ego", task, "official")
    q5 = client.get(f"/kg/{sid}/answers/q5").json()
    q4 = client.get(f"/kg/{sid}/answers/q4").json()
    assert [o["iri"] for o in q5["objects"]] == [o["iri"] for o in q4["objects"]]
    assert all(len(o["future"]) == 2 and isinstance(o["action"], str) for o in q5["objects"])
    q6 = client.get(f"/kg/{sid}/answers/q6").json()
    assert q6["other_cav"] == "cav1" and isinstance(q6["notable"], bool)
    assert q6["objects"][0]["kind"] == "agent" and q6["objects"][0]["future"] == q6["future"]
    q8 = client.get(f"/kg/{sid}/answers/q8").json()
    assert set(q8["speed"]) == set(q8["steering"]) == {"name", "index"}
    assert "speed" not in q4 and "future" not in q4["objects"][0]  # Q1–Q4 keep their shape


def test_bad_parameters_are_problem_documents_that_say_what_is_accepted(
        client: TestClient) -> None:
    post(client, named(synth_scene(seed=1), "bad"))
    for params, field, accepted in (({"semantics": "strict"}, "semantics", "'official'"),
                                    ({"heads": "neural"}, "heads", "'rules'")):
        r = client.get("/kg/bad/answers/q5", params=params)
        assert r.status_code == 422 and r.headers["content-type"] == PROBLEM
        problem = r.json()["problems"][0]
        assert problem["pointer"] == f"/query/{field}" and accepted in problem["expected"]
    r = client.get("/kg/bad/answers/q7", params={"asker": "ghost"})
    assert r.status_code == 400 and r.json()["problems"][0]["expected"] == "one of ego, cav1"
    r = client.get("/kg/bad/answers/Q10")
    assert r.status_code == 404 and "q9" in r.json()["detail"]
    assert client.get("/kg/none/answers/q5").status_code == 404


def test_learned_heads_without_models_are_a_409_that_says_how_to_get_them(
        tmp_path: Path) -> None:
    settings = Settings(memory=True, models_dir=tmp_path)  # an empty models folder
    with TestClient(create_app(settings)) as client:
        post(client, named(synth_scene(seed=2), "m"))
        assert client.get("/kg/m/answers/q5").json()["heads"] == "rules"  # the default
        for task in ("q1", "q5", "q9"):
            r = client.get(f"/kg/m/answers/{task}", params={"heads": "learned"})
            assert r.status_code == 409 and r.headers["content-type"] == PROBLEM
            body = r.json()
            assert body["type"].endswith("/models-unavailable")
            assert "gmark train" in body["detail"] and "heads=rules" in body["detail"]
        (tmp_path / "gmark-corrected.json").write_text(json.dumps({"format": "pickle"}))
        r = client.get("/kg/m/answers/q5")  # installed but unusable: said, not guessed around
        assert r.status_code == 409 and "not a gmark model file" in r.json()["detail"]
        assert client.get("/kg/m/answers/q5", params={"heads": "rules"}).status_code == 200


def test_post_answers_pick_heads_as_get_does(three_cav_scene: dict[str, Any],
                                             tmp_path: Path) -> None:
    """``POST /kg?answers=`` answers any of Q1–Q9 with the heads ``GET`` would use (the shipped
    models by default, ``heads=`` and ``semantics=`` as GET takes them) and says which."""
    raw = three_cav_scene
    sid = raw["scene_id"]
    with TestClient(create_app(Settings(memory=True, ingest_processes=0))) as client:
        body = post(client, raw, "?answers=q1,q5,q9")
        assert body["heads"] == "learned"  # the shipped models, as GET's default
        assert [a["heads"] for a in body["answers"]] == ["learned"] * 3
        assert body["answers"] == [client.get(f"/kg/{sid}/answers/{t}").json()
                                   for t in ("q1", "q5", "q9")]
        body = post(client, raw, "?answers=q4&heads=rules&semantics=official&asker=cav1")
        assert body["heads"] == "rules"
        assert body["answers"] == [expected(raw, "cav1", "q4", "official")]
        r = client.post("/kg?answers=q4&heads=neural", json=named(raw, "never"))
        assert r.status_code == 422 and r.json()["problems"][0]["pointer"] == "/query/heads"
        assert post(client, named(raw, "plain"))["heads"] is None  # no answers asked
    with TestClient(create_app(Settings(memory=True, models_dir=tmp_path))) as client:
        r = client.post("/kg?answers=q1&heads=learned", json=named(raw, "nomodels"))
        assert r.status_code == 409 and r.json()["type"].endswith("/models-unavailable")
        assert client.get("/kg/nomodels").status_code == 404  # refused before it was stored


def test_a_models_folder_that_does_not_exist_is_refused_by_the_settings(tmp_path: Path
                                                                         ) -> None:
    from pydantic import ValidationError

    with pytest.raises(ValidationError, match="models_dir"):
        create_app(Settings(memory=True, models_dir=tmp_path / "missing"))
    (tmp_path / "gone").mkdir()
    app = create_app(Settings(memory=True, models_dir=tmp_path / "gone"))
    (tmp_path / "gone").rmdir()
    with TestClient(app) as client:  # a folder removed after start-up: said, not guessed around
        raw = named(synth_scene(seed=2), "later")
        post(client, raw)
        r = client.get("/kg/later/answers/q1")
        assert r.status_code == 409 and "GMARK_MODELS_DIR" in r.json()["detail"]
        assert client.get("/kg/later/answers/q1", params={"heads": "rules"}).status_code == 200


@pytest.mark.slow
def test_installed_models_answer_by_default(trained_models: Path,
                                            three_cav_scene: dict[str, Any]) -> None:
    raw = three_cav_scene
    with TestClient(create_app(Settings(memory=True, models_dir=trained_models))) as client:
        post(client, raw)
        sid = raw["scene_id"]
        learned_differs = False
        for task in TASKS:
            body = client.get(f"/kg/{sid}/answers/{task}").json()
            assert body["heads"] == "learned"
            assert body == expected(raw, "ego", task, heads="learned", models=trained_models)
            rules = client.get(f"/kg/{sid}/answers/{task}", params={"heads": "rules"}).json()
            assert rules == expected(raw, "ego", task)
            learned_differs |= rules["answer"] != body["answer"]
        assert learned_differs  # the models are really used
        r = client.get(f"/kg/{sid}/answers/q5", params={"semantics": "official"})
        assert r.status_code == 200 and r.json()["heads"] == "rules"  # no official models


def test_the_openapi_document_describes_the_answers() -> None:
    doc = create_app(Settings(memory=True)).openapi()
    op = doc["paths"]["/kg/{scene_id}/answers/{task}"]["get"]
    params = {p["name"]: p for p in op["parameters"]}
    assert {"asker", "semantics", "heads"} <= set(params)
    assert "409" in op["responses"]
    props = doc["components"]["schemas"]["AnswerOut"]["properties"]
    assert {"heads", "waypoints", "speed", "steering", "other_cav", "notable"} <= set(props)
    obj = doc["components"]["schemas"]["AnswerObjectOut"]["properties"]
    assert {"iri", "class", "future", "action"} <= set(obj)


def test_answers_use_trust_unless_trust_false(make_client: Any, tmp_path: Path) -> None:
    """A car only CAV_1 reports 12 m from the ego in its clear view conflicts with the ego's free
    space: the service's answers leave it out (POST /kg?answers= and GET …/answers/q4) and say
    so; ``trust=false`` keeps it."""
    from tests.conftest import agent, obs, scene

    raw = scene([agent("ego", "ego", planned_trajectory=[[5, 0], [10, 0]]),
                 agent("cav1", x=-30.0, y=0.0, planned_trajectory=[[-20, 0], [-10, 0], [0, 0]],
                       observations=[obs("c1", -12.0, 3.0)])], scene_id="ghost/trust")
    client = make_client(models_dir=tmp_path)
    for trust, kept in (("true", False), ("false", True)):
        posted = post(client, raw, f"?answers=q4&asker=cav1&trust={trust}")["answers"][0]
        got = client.get("/kg/ghost/trust/answers/q4",
                         params={"asker": "cav1", "heads": "rules", "trust": trust}).json()
        for answer in (posted, got):
            assert answer["trust"] is not kept
            assert ([-12.0, 3.0] in [[o["x_m"], o["y_m"]] for o in answer["objects"]]) is kept
    assert client.get("/kg/ghost/trust/answers/q4", params={"asker": "cav1"}).json()["trust"]
