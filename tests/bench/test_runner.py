"""``gmark bench make`` + ``gmark bench run`` on a tiny simulated kit, and leakage checks."""

from __future__ import annotations

import hashlib
import json
from dataclasses import replace
from pathlib import Path

import pytest

from gmark_rdf.bench.records import load_questions
from gmark_rdf.bench.run import PUBLISHED, run_benchmark
from gmark_rdf.cli.main import main
from gmark_rdf.heads.learned.model_file import default_model_path

METHODS = ("gmark", "ego-only", "late-fusion", "flat")


@pytest.fixture(scope="module")
def bench_dir(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("bench")
    kit = root / "kit"
    assert main(["sim", "--scenes", "1", "--frames", "60", "--seed", "0", "--out", str(kit)]) == 0
    split = next(p for p in sorted(kit.glob("*.jsonl.gz")) if p.stat().st_size > 100)
    out = root / "b"
    assert (
        main(
            [
                "bench",
                "make",
                "--kit",
                str(split),
                "--profile",
                "realistic",
                "--seed",
                "0",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    return out


def test_make_writes_scenes_questions_manifest(bench_dir: Path) -> None:
    manifest = json.loads((bench_dir / "manifest.json").read_text())
    questions = load_questions(bench_dir / "questions.json")
    c = manifest["counts"]
    assert c["frames_used"] == 30 and c["frames_skipped"] == 30  # 60 frames, 3 s horizon
    assert c["questions"] == len(questions) == 30 * 2 * 9
    assert len(manifest["scenes"]) == 30 and len(manifest["skipped_frames"]) == 30
    assert manifest["profile"] == "realistic" and manifest["rules"] == "official"
    assert manifest["kit"]["source"]["kind"] == "simulated"  # a gmark sim kit says so
    assert len(manifest["kit"]["sha256"]) == 64
    scene = json.loads((bench_dir / manifest["scenes"][-1]["file"]).read_text())
    assert {a["agent_id"] for a in scene["agents"]} == {"ego", "cav1"}
    assert len(scene["history"]) == 5
    assert scene["agents"][1]["timestamp_s"] < scene["timestamp_s"]  # partner latency kept


def test_make_refuses_a_kit_folder(tmp_path: Path, bench_dir: Path) -> None:
    kit_dir = Path(json.loads((bench_dir / "manifest.json").read_text())["kit"]["path"]).parent
    assert main(["bench", "make", "--kit", str(kit_dir), "--out", str(tmp_path / "x")]) == 2


def test_run_every_method_writes_answers_and_table(bench_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert (
        main(["bench", "run", "--bench", str(bench_dir), "--method", *METHODS, "--out", str(out)])
        == 0
    )
    n = len(load_questions(bench_dir / "questions.json"))
    for m in METHODS:
        lines = (out / f"answers_{m}.jsonl").read_text().splitlines()
        assert len(lines) == n
        assert all(isinstance(json.loads(line)["outputs"], str) for line in lines)
    md = (out / "results.md").read_text()
    assert "gmark-rdf (KG) — simulated realistic detections, official rules, seed 0" in md
    for label, _ in PUBLISHED:
        assert label in md
    res = json.loads((out / "results.json").read_text())
    runs = {r["method"]: r for r in res["runs"]}
    assert set(runs) == set(METHODS)
    # the shipped model files answered (the default): each named with its sha256
    assert {r["heads"] for r in res["runs"]} == {"learned"}
    assert res["model_files"] == [
        {"method": m, "semantics": "official", "path": str(default_model_path(m, "official")),
         "sha256": hashlib.sha256(default_model_path(m, "official").read_bytes()).hexdigest()}
        for m in sorted(METHODS)]
    g = runs["gmark"]["report"]
    # the asker's plan is the NQ9 reference: an unobstructed plan must come back nearly exact
    assert g["nq9"]["l2_avg"] < 1.0
    assert g["nq6"]["accuracy"] >= 0.8
    assert g["nq4"]["existence_f1"] > 0.8
    for m in METHODS:
        assert 0.0 <= runs[m]["table"]["NQ1 F1"] <= 1.0
    # cooperation must matter: the asker alone misses what only its partner sees
    assert (
        runs["ego-only"]["report"]["nq3"]["n_predicted_objects"] <= g["nq3"]["n_predicted_objects"]
    )


def test_contexts_are_rebuilt_from_predictions(bench_dir: Path) -> None:
    run = run_benchmark(bench_dir, "gmark")
    by_key = {
        (r.node, r.scenario_index, r.local_timestamp_index, r.asker_cav_id): (r, o)
        for r, o in zip(run.records, run.outputs, strict=True)
    }
    for (node, s, t, a), (rec, _) in by_key.items():
        if node == 4:
            nq1 = by_key[(1, s, t, a)][1]
            assert nq1 in rec.question
        if node == 9:
            assert by_key[(8, s, t, a)][1] in rec.question


def _scramble(r):
    return replace(
        r,
        answer="There is a car at (99.9,99.9). ",
        distance_to_waypoint=(0.1,) if r.distance_to_waypoint else r.distance_to_waypoint,
        future_time=(29.0,) if r.future_time else r.future_time,
        suggested_speed_idx=4 if r.suggested_speed_idx is not None else None,
        suggested_steering_idx=0 if r.suggested_steering_idx is not None else None,
        dist=0.0 if r.dist is not None else None,
        angle=-90.0 if r.angle is not None else None,
        qa_sub_type=0,
        future_trajectory_str_in_ego="[(1.0,1.0),(2.0,2.0),(3.0,3.0),(4.0,4.0),(5.0,5.0),(6.0,6.0)]",
        future_trajectory_str_in_self="[(1.0,1.0)]",
        another_cav_is_notable_object=None if r.another_cav_is_notable_object is None else 2,
        future_boxes_bev=None,
    )


def test_answers_do_not_depend_on_reference_fields(bench_dir: Path) -> None:
    questions = load_questions(bench_dir / "questions.json")
    clean = run_benchmark(bench_dir, "gmark", questions=questions)
    scrambled = run_benchmark(bench_dir, "gmark", questions=[_scramble(q) for q in questions])
    assert clean.outputs == scrambled.outputs
    # and a scrambled reference does change the score (the test can fail)
    assert clean.report.to_dict()["nq9"]["l2_avg"] != scrambled.report.to_dict()["nq9"]["l2_avg"]


def test_a_bench_scene_that_breaks_the_contract_is_named_by_its_file(
    bench_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import shutil

    b = tmp_path / "b"
    shutil.copytree(bench_dir, b)
    manifest = json.loads((b / "manifest.json").read_text())
    first = b / manifest["scenes"][0]["file"]
    raw = json.loads(first.read_text())
    raw["agents"][0]["observations"][0]["length_m"] = -4.0  # a kit box of negative size
    first.write_text(json.dumps(raw))
    assert main(["bench", "run", "--bench", str(b), "--method", "gmark", "--heads", "rules"]) == 2
    err = json.loads(capsys.readouterr().err)
    assert str(first) in err["error"] and "gmark bench make" in err["error"]
    assert err["problems"][0]["pointer"] == "/agents/0/observations/0/length_m"
