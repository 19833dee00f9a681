"""``bench make`` on kits with poses in part, none, or starting late; the kit-source label."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from bench_kits import moving_kit, with_poses_only, write_kit

from gmark_rdf.bench.kit import describe_kit_inputs
from gmark_rdf.bench.make import make_benchmark
from gmark_rdf.bench.records import load_questions
from gmark_rdf.bench.run import run_label
from gmark_rdf.cli.main import main
from gmark_rdf.errors import InputError

REAL_FIELDS = {"visibility_method": "cmp_per_cav_kitti_labels+cav1_selfbox_removed"}


def _real_like(frames: list[dict]) -> list[dict]:
    return [dict(f, **REAL_FIELDS, scene_name="testoutput_CAV_data_x") for f in frames]


@pytest.fixture(scope="module")
def partial_kit(tmp_path_factory) -> Path:
    """One 60-frame scene with poses on frames 10..55 only, as the real test kit has."""
    frames = with_poses_only(_real_like(moving_kit(60)), range(10, 56))
    return write_kit(frames, tmp_path_factory.mktemp("kit") / "test.jsonl.gz")


def test_partial_poses_build_every_buildable_frame_and_count_the_rest(
    partial_kit: Path, tmp_path: Path
) -> None:
    m = make_benchmark(partial_kit, tmp_path / "b", profile="realistic", history=5)
    c = m["counts"]
    # 14 frames without poses; of the 46 with poses, 10..25 have a 3 s future with poses
    assert c["skipped"] == {
        "no_pose": 14,
        "no_future_window": 30,
        "no_visibility": 0,
        "no_history": 0,
    }
    assert (c["frames_used"], c["frames_skipped"], c["kit_frames"]) == (16, 44, 60)
    assert c["history_truncated"] == 5  # frames 10..14 have fewer than 5 earlier pose frames
    assert [s["frame"] for s in m["scenes"]] == list(range(10, 26))
    assert [s["history_frames"] for s in m["scenes"]][:6] == [0, 1, 2, 3, 4, 5]
    assert {s["reason"] for s in m["skipped_frames"] if s["frame"] < 10} == {"no_pose"}
    first = json.loads((tmp_path / "b" / m["scenes"][0]["file"]).read_text())
    assert first["history"] == [] and first["scene_id"].endswith(":10")
    assert len(load_questions(tmp_path / "b" / "questions.json")) == 16 * 2 * 9


def test_min_history_skips_frames_and_their_questions(partial_kit: Path, tmp_path: Path) -> None:
    m = make_benchmark(partial_kit, tmp_path / "b", profile="oracle", history=5, min_history=3)
    assert m["counts"]["skipped"]["no_history"] == 3  # frames 10, 11, 12
    assert m["scenes"][0]["frame"] == 13
    questions = load_questions(tmp_path / "b" / "questions.json")
    assert {q.local_timestamp_index for q in questions} == set(range(13, 26))
    for node in range(1, 10):  # ids renumbered from 0 per node, as in the official files
        assert [q.id for q in questions if q.node == node] == list(range(13 * 2))
    with pytest.raises(InputError, match="min_history"):
        make_benchmark(partial_kit, tmp_path / "c", history=2, min_history=3)


def test_cli_prints_the_skip_counts_per_reason(
    partial_kit: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["bench", "make", "--kit", str(partial_kit), "--profile", "oracle"]
    assert main([*args, "--out", str(tmp_path / "b")]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["skipped"] == {
        "no_pose": 14,
        "no_future_window": 30,
        "no_visibility": 0,
        "no_history": 0,
    }
    assert printed["kit_source"] == "real"


def test_a_kit_without_any_pose_is_an_input_error_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    kit = write_kit(with_poses_only(moving_kit(40), range(0)), tmp_path / "train.jsonl.gz")
    out = tmp_path / "b"
    assert main(["bench", "make", "--kit", str(kit), "--out", str(out)]) == 2
    err = capsys.readouterr()
    assert "40 no_pose, 0 no_future_window, 0 no_visibility, 0 no_history" in err.out + err.err
    assert not out.exists()


def test_a_kit_that_starts_at_frame_40(tmp_path: Path) -> None:
    frames = [f for f in moving_kit(80) if f["frame"] >= 40]
    m = make_benchmark(write_kit(frames, tmp_path / "k.jsonl.gz"), tmp_path / "b", history=2)
    assert [(s["local_timestamp_index"], s["frame"]) for s in m["scenes"]] == [
        (f, f) for f in range(40, 50)
    ]
    assert m["scenes"][0]["file"] == "scenes/s000_f00040.json"
    questions = load_questions(tmp_path / "b" / "questions.json")
    assert {q.local_timestamp_index for q in questions} == set(range(40, 50))


def test_kit_source_comes_from_the_frames_not_the_file_name(tmp_path: Path) -> None:
    sim_named_real = write_kit(_real_like(moving_kit(31)), tmp_path / "sim_val.jsonl.gz")
    real = make_benchmark(sim_named_real, tmp_path / "r", profile="oracle", history=0)
    assert real["kit"]["source"]["kind"] == "real" and real["kit"]["source"]["split"] == "test"
    label = run_label("gmark", real)
    assert label.startswith("gmark-rdf (KG) — real V2V4Real test frames, oracle detections, ")
    sim = [dict(f, v="sim-1.0.0", visibility_method="sim_raycast") for f in moving_kit(31)]
    named_real = write_kit(sim, tmp_path / "v2v4real_test.jsonl.gz")
    m = make_benchmark(named_real, tmp_path / "s", profile="oracle", history=0)
    assert m["kit"]["source"]["kind"] == "simulated"
    assert describe_kit_inputs(m) == "simulated oracle detections"
    # hand-made frames that name no visibility method are neither
    plain = make_benchmark(
        write_kit(moving_kit(31), tmp_path / "k.jsonl.gz"), tmp_path / "p", history=0
    )
    assert plain["kit"]["source"]["kind"] == "unknown"
    assert "unrecorded origin" in describe_kit_inputs(plain)


@pytest.mark.parametrize(
    "edit",
    [
        {"visibility_method": "unavailable"},
        {"visible_to": None},
        {"visible_to": {"ego": [10, 11]}},  # no cav1 list
    ],
)
def test_a_frame_without_usable_visibility_is_skipped_and_counted(
    tmp_path: Path, edit: dict
) -> None:
    frames = _real_like(moving_kit(40))
    frames[3] = {**frames[3], **edit}
    m = make_benchmark(write_kit(frames, tmp_path / "k.jsonl.gz"), tmp_path / "b")
    assert m["counts"]["skipped"]["no_visibility"] == 1
    assert {"scenario_index": 0, "frame": 3, "reason": "no_visibility"} in m["skipped_frames"]
    assert 3 not in [s["frame"] for s in m["scenes"]]
    assert m["counts"]["frames_used"] == 9  # frames 0..9 have a 3 s future; frame 3 left out


def test_a_negative_seed_is_an_input_error(tmp_path: Path, capsys) -> None:
    kit = write_kit(moving_kit(40), tmp_path / "k.jsonl.gz")
    assert main(["bench", "make", "--kit", str(kit), "--seed", "-1", "--out", str(tmp_path)]) == 2
    assert "seed must be an integer >= 0" in capsys.readouterr().err


def test_a_third_cav_with_a_pose_on_some_frames_only(tmp_path: Path) -> None:
    """CAV_2 carries a pose on frames 2..5 only: those frames' scenes have three agents and a
    pose run of those frames; the others keep two (no KeyError for its missing pose)."""
    frames = _real_like(moving_kit(40))
    for f in frames[2:6]:
        f["poses"] = {**f["poses"], "cav2_lidar_to_world": f["poses"]["cav1_lidar_to_world"]}
        f["visible_to"] = {**f["visible_to"], "cav2": [12]}
    m = make_benchmark(write_kit(frames, tmp_path / "k.jsonl.gz"), tmp_path / "b", history=5)
    agents = {}
    for s in m["scenes"]:
        scene = json.loads((tmp_path / "b" / s["file"]).read_text())
        agents[s["frame"]] = (len(scene["agents"]), len(scene["history"]))
    assert agents[2] == (3, 0) and agents[5] == (3, 3) and agents[6] == (2, 5)
    assert agents[1] == (2, 1)
