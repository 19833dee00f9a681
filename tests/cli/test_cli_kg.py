import json

import pytest

from gmark_rdf.cli.main import main
from tests.conftest import random_scene


def write(tmp_path, name, obj):
    p = tmp_path / name
    p.write_text(json.dumps(obj))
    return p


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_build_validate_and_round_trip(tmp_path, capsys):
    scene = write(tmp_path, "s.json", random_scene(1))
    for fmt in ("ttl", "trig", "nt", "jsonld"):
        out = tmp_path / f"g.{fmt}"
        code, stdout, _ = run(capsys, "build", str(scene), "-o", str(out), "--validate")
        assert code == 0
        summary = json.loads(stdout)
        assert summary["validation"]["conforms"] is True
        assert summary["counts"]["triples"] > 0 and out.stat().st_size > 0
        assert set(summary["timings_ms"]) >= {
            "parse_ms",
            "association_ms",
            "enrichment_ms",
            "materialize_ms",
            "validate_ms",
        }
        code, stdout, _ = run(capsys, "validate", str(out))
        assert code == 0 and json.loads(stdout)["conforms"] is True


def test_a_binding_in_double_quotes_is_a_string():
    import pyoxigraph as ox

    from gmark_rdf.cli.kg import parse_binding

    assert parse_binding('v="<3"') == ("v", ox.Literal("<3"))
    assert parse_binding('v="12"') == ("v", ox.Literal("12"))
    assert parse_binding("v=12") == ("v", ox.Literal(12))


def test_build_prints_the_graph_iri_a_query_binds(tmp_path, capsys):
    """An id with a ':' (as bench make writes them) is percent-encoded in the graph IRI: the
    summary gives the IRI to bind, and binding it finds the scene's hypotheses."""
    raw = random_scene(1)
    raw["scene_id"] = "run_0:50"
    scene, db = write(tmp_path, "s.json", raw), tmp_path / "db"
    code, stdout, _ = run(capsys, "build", str(scene), "--store", str(db))
    graph = json.loads(stdout)["graph"]
    assert code == 0 and graph == "https://w3id.org/gmark/scene/run_0%3A50"
    code, stdout, _ = run(capsys, "query", "queries/support.rq", "--store", str(db),
                          "--bind", f"scene=<{graph}>")
    assert code == 0 and json.loads(stdout)["results"]["bindings"]


@pytest.mark.parametrize("breakage", ["type", "nan", "dup", "no_ego", "class"])
def test_invalid_scene_exits_nonzero_and_writes_nothing(tmp_path, capsys, breakage):
    raw = random_scene(2)
    o = raw["agents"][0]["observations"][0]
    if breakage == "type":
        o["x_m"] = "ten"
    elif breakage == "nan":
        o["confidence"] = float("nan")
    elif breakage == "dup":
        raw["agents"][1]["observations"].append(dict(o))
    elif breakage == "no_ego":
        raw["agents"][0]["role"] = "partner"
    else:
        o["class"] = "dragon"
    scene = tmp_path / "bad.json"
    scene.write_text(json.dumps(raw, allow_nan=True))
    out = tmp_path / "g.ttl"
    store = tmp_path / "store"
    code, _stdout, stderr = run(capsys, "build", str(scene), "-o", str(out), "--store", str(store))
    assert code == 2
    err = json.loads(stderr)
    assert err["problems"] and all(
        {"pointer", "found", "expected"} <= set(p) for p in err["problems"]
    )
    assert not out.exists() and not store.exists()


def test_not_json_is_a_clear_error(tmp_path, capsys):
    p = tmp_path / "x.json"
    p.write_text("{not json")
    code, _, stderr = run(capsys, "build", str(p))
    assert code == 2 and "not valid JSON" in stderr
    p.write_text('{"x": 1' + "0" * 5000 + "}")  # past Python's 4300-digit limit
    code, _, stderr = run(capsys, "build", str(p))
    assert code == 2 and "not valid JSON" in stderr
    p.write_bytes(b"\xff\xfe\xfa")  # not text
    code, _, stderr = run(capsys, "build", str(p))
    assert code == 2 and "not valid JSON" in stderr


def test_a_utf8_byte_order_mark_is_ignored_as_over_http(tmp_path, capsys):
    p = tmp_path / "bom.json"
    p.write_bytes(b"\xef\xbb\xbf" + json.dumps(random_scene(2)).encode())
    assert run(capsys, "build", str(p))[0] == 0


@pytest.mark.parametrize("argv", [["synth", "--agents", "0"], ["synth", "--agents", "64"],
                                  ["demo", "--agents", "0"]])
def test_simulator_parameters_it_cannot_satisfy_are_input_errors(tmp_path, capsys, argv):
    code, _, stderr = run(capsys, *argv, *(["--out", str(tmp_path)] if argv[0] == "demo" else []))
    assert code == 2 and "--agents" in json.loads(stderr)["problems"][0]["found"]


def test_serve_refuses_a_port_out_of_range_and_a_missing_env_file(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["serve", "--memory", "--port", "99999"])
    assert exit_.value.code == 2 and "not a TCP port" in capsys.readouterr().err
    code, _, stderr = run(capsys, "serve", "--memory", "--env-file", "/nonexistent/x.env")
    assert code == 1 and "no such file" in stderr


def test_query_a_store_with_typed_bindings(tmp_path, capsys):
    scene = write(tmp_path, "s.json", random_scene(3))
    store = tmp_path / "store"
    assert run(capsys, "build", str(scene), "--store", str(store))[0] == 0
    q = tmp_path / "count.rq"
    q.write_text(
        "SELECT (COUNT(?h) AS ?n) ?g WHERE { GRAPH ?g { ?h a "
        "<https://w3id.org/gmark/ns#ObjectHypothesis> } } GROUP BY ?g"
    )
    code, stdout, _ = run(
        capsys,
        "query",
        str(q),
        "--store",
        str(store),
        "--bind",
        "g=<https://w3id.org/gmark/scene/rand-3>",
    )
    assert code == 0
    rows = json.loads(stdout)["results"]["bindings"]
    assert len(rows) == 1 and int(rows[0]["n"]["value"]) > 0
    q.write_text("SELECT * WHERE { SERVICE <http://example.org/sparql> { ?s ?p ?o } }")
    code, _, stderr = run(capsys, "query", str(q), "--store", str(store))
    assert code == 2 and "SERVICE" in stderr
    q.write_text("SELECT ?g WHERE { GRAPH ?g { ?s ?p ?o } } LIMIT 1")
    for bad, says in [(["--bind", "g=<not an iri>"], "bad binding"),
                      (["--bind", "g=<urn:open"], "no closing"),
                      (["--bind", "nosuchvar=3"], "cannot run"),
                      ([], "update")]:
        if not bad:
            q.write_text("DROP ALL")
        code, _, stderr = run(capsys, "query", str(q), "--store", str(store), *bad)
        assert code == 2 and says in stderr, stderr
    code, _, stderr = run(capsys, "query", str(tmp_path / "missing.rq"), "--store", str(store))
    assert code == 2 and "cannot read" in stderr


def test_answer_all_tasks_both_engines_agree(tmp_path, capsys):
    scene = write(tmp_path, "s.json", random_scene(4))
    outs = {}
    for engine in ("sparql", "memory"):
        code, stdout, _ = run(
            capsys, "answer", str(scene), "--task", "all", "--asker", "cav1", "--engine", engine
        )
        assert code == 0
        outs[engine] = json.loads(stdout)
    assert outs["sparql"] == outs["memory"]
    assert [a["task"] for a in outs["sparql"]] == [f"q{n}" for n in range(1, 10)]
    assert {a["heads"] for a in outs["sparql"]} == {"learned"}  # the shipped models
    code, _, stderr = run(capsys, "answer", str(scene), "--task", "q1", "--asker", "zz")
    assert code == 2 and "no agent" in stderr
    code, _, stderr = run(capsys, "answer", str(scene), "--task", "q10")
    assert code == 2 and "q1, q2, q3, q4, q5, q6, q7, q8, q9" in stderr


def test_answer_prints_what_the_service_answers_from_the_stored_graph(tmp_path, capsys):
    from fastapi.testclient import TestClient

    from gmark_rdf.service import Settings, create_app
    from gmark_rdf.sim.synth import synth_scene

    raw = synth_scene(agents=3, seed=6, history=4)  # history: the store keeps only the chains
    scene = write(tmp_path, "s.json", raw)
    with TestClient(create_app(Settings(memory=True))) as client:
        assert client.post("/kg", json=raw).status_code == 201
        for task, asker in (("q5", "ego"), ("q6", "cav2"), ("q7", "cav1"), ("q9", "ego")):
            served = client.get(f"/kg/{raw['scene_id']}/answers/{task}",
                                params={"asker": asker, "semantics": "official"}).json()
            for engine in ("sparql", "memory"):
                code, stdout, _ = run(capsys, "answer", str(scene), "--task", task, "--asker",
                                      asker, "--engine", engine, "--semantics", "official")
                assert code == 0 and json.loads(stdout) == served, (task, engine)


def test_answer_with_learned_heads_needs_models(tmp_path, capsys):
    scene = write(tmp_path, "s.json", random_scene(5))
    empty = tmp_path / "models"
    empty.mkdir()
    code, _, stderr = run(capsys, "answer", str(scene), "--task", "q5", "--heads", "learned",
                          "--models", str(empty))
    assert code == 2 and "gmark train" in stderr and "--heads rules" in stderr
    code, _, stderr = run(capsys, "answer", str(scene), "--task", "q5", "--models",
                          str(tmp_path / "nowhere"))
    assert code == 2 and "does not exist" in stderr and "--heads rules" in stderr


@pytest.mark.slow
def test_answer_with_trained_models(tmp_path, capsys, trained_models):
    from gmark_rdf.heads.answers import TASKS, answer_tasks, heads_config
    from gmark_rdf.kg import build_kg
    from gmark_rdf.scene import parse_scene

    raw = random_scene(6, 3, 30)
    scene = write(tmp_path, "s.json", raw)
    code, stdout, _ = run(capsys, "answer", str(scene), "--task", "all", "--models",
                          str(trained_models))
    assert code == 0
    cfg = heads_config("corrected", "learned", trained_models)
    assert json.loads(stdout) == [
        a.to_dict() for a in answer_tasks(build_kg(parse_scene(raw)), "ego", TASKS, cfg)]
    assert {a["heads"] for a in json.loads(stdout)} == {"learned"}


def test_schema_command(capsys):
    code, stdout, _ = run(capsys, "schema")
    assert code == 0 and json.loads(stdout)["title"].startswith("gmark-rdf scene")


def test_answer_for_another_planned_trajectory(tmp_path, capsys):
    from tests.conftest import agent, obs, scene

    raw = scene(
        [
            agent(
                "ego",
                "ego",
                planned_trajectory=[[10, 0], [20, 0]],
                observations=[obs("e1", 15.0, 0.0), obs("e2", 15.0, 30.0)],
            )
        ],
        scene_id="wi",
    )
    path = write(tmp_path, "s.json", raw)
    code, stdout, _ = run(capsys, "answer", str(path), "--task", "q4")
    assert code == 0 and json.loads(stdout)["answer"] == "There is a car at (15.0,0.0). "
    turn = "[[5,5],[10,15],[15,25]]"  # a right turn toward the car at (15, 30)
    code, stdout, _ = run(capsys, "answer", str(path), "--task", "q4", "--trajectory", turn)
    assert code == 0 and json.loads(stdout)["answer"] == "There is a car at (15.0,30.0). "
    for bad in ("[[5,5],[1]]", "not json", "[]", '[["a","b"]]', "[[5000,0]]",
                "[[1" + "0" * 5000 + ",0]]", "[[1" + "0" * 400 + ",0]]"):
        code, _, stderr = run(capsys, "answer", str(path), "--task", "q4", "--trajectory", bad)
        assert code == 2 and json.loads(stderr)["problems"], bad
