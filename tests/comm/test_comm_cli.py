"""``gmark msg`` and message sets as the input of ``gmark build`` / ``gmark answer`` /
``POST /kg``; ``gmark bench comm`` on a tiny simulated bench and the real dev sample."""

from __future__ import annotations

import base64
import json
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from gmark_rdf.cli.main import main
from gmark_rdf.service.app import create_app
from gmark_rdf.service.settings import Settings
from tests.conftest import random_scene

DEV_KIT = (Path(__file__).resolve().parents[3] / "shared" / "data" / "v2vgot_real_dev"
           / "test_dev.jsonl.gz")
V2X = "application/vnd.gmark.v2x+json"


@pytest.fixture()
def message_set(tmp_path: Path) -> Path:
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps(random_scene(5, 2, 8)))
    out = tmp_path / "set.json"
    assert main(["msg", "encode", str(scene), "--out", str(out)]) == 0
    return out


def _answer(path: Path, capsys: pytest.CaptureFixture[str]) -> list[dict]:
    assert main(["answer", str(path), "--task", "all", "--heads", "rules"]) == 0
    return json.loads(capsys.readouterr().out)


def test_answer_and_build_take_a_message_set(message_set, tmp_path, capsys):
    scene = tmp_path / "scene.json"
    capsys.readouterr()
    direct, from_messages = _answer(scene, capsys), _answer(message_set, capsys)
    assert [a["answer"] for a in direct] == [a["answer"] for a in from_messages]
    assert main(["build", str(message_set), "-o", str(tmp_path / "g.ttl")]) == 0
    assert "gmark:Detection" in (tmp_path / "g.ttl").read_text()


def test_inspect_and_rdf(message_set, capsys):
    capsys.readouterr()
    assert main(["msg", "inspect", str(message_set)]) == 0
    shown = json.loads(capsys.readouterr().out)
    msg = shown["frames"][-1]["messages"][1]
    assert msg["protocol_version"] == 1 and msg["station_label"] == "cav1"
    assert len(msg["perceived_objects"]) == len(random_scene(5, 2, 8)["agents"][1]["observations"])
    assert main(["msg", "rdf", str(message_set), "--message", "1", "--format", "nt"]) == 0
    nt = capsys.readouterr().out
    assert "PartnerVehicle" in nt and "hypothesis" not in nt.lower()


def test_cli_refuses_a_truncated_message_with_exit_2(message_set, capsys):
    env = json.loads(message_set.read_text())
    data = base64.b64decode(env["frames"][-1]["messages"][1])
    env["frames"][-1]["messages"][1] = base64.b64encode(data[:-3]).decode()
    message_set.write_text(json.dumps(env))
    capsys.readouterr()
    assert main(["answer", str(message_set), "--task", "q1"]) == 2
    err = json.loads(capsys.readouterr().err)
    assert err["problems"][0]["pointer"].startswith("/frames/0/messages/1")
    assert main(["msg", "inspect", str(message_set)]) == 2


def test_post_kg_takes_a_message_set_and_refuses_a_bad_one(message_set):
    with TestClient(create_app(Settings(memory=True, ingest_processes=0))) as client:
        body = message_set.read_bytes()
        r = client.post("/kg", content=body, headers={"Content-Type": V2X})
        assert r.status_code == 201, r.text
        env = json.loads(body)
        env["scene_id"] = "other"
        env["frames"][-1]["messages"][0] = base64.b64encode(b"\x00\xff\xff").decode()
        r = client.post("/kg", content=json.dumps(env), headers={"Content-Type": V2X})
        assert r.status_code == 422
        assert r.headers["content-type"].startswith("application/problem+json")
        assert r.json()["type"].endswith("/message-refused")
        assert r.json()["problems"][0]["pointer"] == "/frames/0/messages/0/header/protocolVersion"
        assert client.get("/kg/other").status_code == 404  # nothing stored
        assert V2X in client.get("/openapi.json").json()["paths"]["/kg"]["post"][
            "requestBody"]["content"]


def test_post_kg_says_when_a_body_is_sent_as_the_other_content_type(message_set, tmp_path):
    """A message set posted as application/json, or a scene as the message-set type, is a 415
    saying what the body looks like and which Content-Type to send (not a list of field errors
    of the other format); nothing is stored."""
    scene = (tmp_path / "scene.json").read_bytes()
    with TestClient(create_app(Settings(memory=True, ingest_processes=0))) as client:
        for body, sent_as, looks, send in ((message_set.read_bytes(), "application/json",
                                            "message set", V2X),
                                           (scene, V2X, "scene JSON", "application/json")):
            r = client.post("/kg", content=body, headers={"Content-Type": sent_as})
            assert r.status_code == 415, r.text
            assert r.headers["content-type"].startswith("application/problem+json")
            assert r.json()["type"].endswith("/content-type-mismatch")
            assert f"this looks like a {looks}" in r.json()["detail"]
            assert f"Content-Type: {send}" in r.json()["detail"]
            assert [p["pointer"] for p in r.json()["problems"]] == ["/"]
        assert client.get("/kg").json()["total"] == 0
        # a broken body of the right type still gets its own problems
        r = client.post("/kg", content=b'{"agents": 3}', headers={"Content-Type": V2X})
        assert r.status_code == 415  # a scene's shape, however broken
        r = client.post("/kg", json={"format": "gmark-v2x-set", "version": 2})
        assert r.status_code == 415 and V2X in r.json()["detail"]
        r = client.post("/kg", json={"scene_id": "x"})  # no evident shape: the contract's list
        assert r.status_code == 422 and r.json()["type"].endswith("/scene-contract")


def test_cli_reads_a_set_with_a_broken_envelope_as_a_message_set(message_set, capsys):
    env = json.loads(message_set.read_text())
    env["format"] = "gmark-v2x"  # a typo: still evidently a message set (frames, no agents)
    message_set.write_text(json.dumps(env))
    capsys.readouterr()
    assert main(["build", str(message_set)]) == 2
    err = json.loads(capsys.readouterr().err)
    assert [p["pointer"] for p in err["problems"]] == ["/format"]


def test_a_batch_build_takes_a_message_set(message_set, tmp_path, capsys):
    folder = tmp_path / "in"
    folder.mkdir()
    (folder / "a.json").write_bytes(message_set.read_bytes())
    (folder / "b.json").write_bytes((tmp_path / "scene.json").read_bytes())
    capsys.readouterr()
    assert main(["build", str(folder)]) == 0
    assert json.loads(capsys.readouterr().out)["ok"] == 2


def _stale(message_set: Path) -> Path:
    """The set with its current frame ~1,000 s after its messages: latency compensation (found
    while parsing the decoded scene) moves the partners' positions kilometres away."""
    env = json.loads(message_set.read_text())
    env["frames"][-1]["timestamp_s"] += 1000.0
    message_set.write_text(json.dumps(env))
    return message_set


def test_cli_names_the_message_and_its_field_for_a_problem_of_the_decoded_scene(
        message_set, capsys):
    capsys.readouterr()
    for command in (["answer", str(_stale(message_set)), "--task", "q1", "--heads", "rules"],
                    ["build", str(message_set)]):
        assert main(command) == 2
        err = json.loads(capsys.readouterr().err)
        pointers = [p["pointer"] for p in err["problems"]]
        assert pointers and all(p.startswith("/frames/0/messages/") and
                                p.endswith("/management/referenceTime") for p in pointers)
        assert "(station " in err["error"] and "field management/referenceTime" in err["error"]


def test_post_kg_refuses_a_problem_of_the_decoded_scene_as_a_message(message_set):
    with TestClient(create_app(Settings(memory=True, ingest_processes=0))) as client:
        r = client.post("/kg", content=_stale(message_set).read_bytes(),
                        headers={"Content-Type": V2X})
    assert r.status_code == 422
    assert r.json()["type"].endswith("/message-refused")
    assert r.json()["problems"][0]["pointer"].startswith("/frames/0/messages/")
    assert "(station " in r.json()["detail"]


def _bench(tmp: Path, kit: Path) -> Path:
    out = tmp / "b"
    assert main(["bench", "make", "--kit", str(kit), "--profile", "realistic", "--seed", "0",
                 "--out", str(out)]) == 0
    return out


def _check_comm(bench: Path, out: Path) -> dict:
    assert main(["bench", "comm", "--bench", str(bench), "--out", str(out)]) == 0
    result = json.loads(out.read_text())
    for kind in ("message", "message_json", "scene_turtle"):
        assert set(result["bytes_per_sample"][kind]) >= {"mean", "p95", "max"}
    assert result["per_partner_message"]["max"] <= 2000
    assert result["bytes_per_sample"]["message"]["mean"] < result["bytes_per_sample"][
        "message_json"]["mean"] < result["bytes_per_sample"]["scene_turtle"]["mean"]
    assert set(result["scores"]["direct"]) >= {f"nq{n}" for n in range(1, 10)}
    assert result["scores"]["round_trip"] == result["scores"]["direct"]
    assert result["equal"] and not result["changed"]
    return result


def test_bench_comm_on_a_simulated_bench(tmp_path):
    kit = tmp_path / "kit"
    assert main(["sim", "--scenes", "1", "--frames", "60", "--seed", "0", "--out", str(kit)]) == 0
    split = next(p for p in sorted(kit.glob("*.jsonl.gz")) if p.stat().st_size > 100)
    _check_comm(_bench(tmp_path, split), tmp_path / "comm.json")


@pytest.mark.shared_data
def test_bench_comm_on_the_real_dev_sample(tmp_path):
    if not DEV_KIT.is_file():
        pytest.skip(f"real V2V-GoT-QA development sample absent at {DEV_KIT} (../shared/data)")
    _check_comm(_bench(tmp_path, DEV_KIT), tmp_path / "comm.json")
