"""The generator and ``bench make`` on the real development sample (V2V4Real test scenes 3 and 7,
``../shared/data/v2vgot_real_dev``): its frames have poses only in part (scene 3 frames 43–84,
scene 7 frames 54–94), and its released records are the official answers for those frames."""

from __future__ import annotations

from pathlib import Path

import pytest

from gmark_rdf.bench.compare import compare_records
from gmark_rdf.bench.generate import generate_question_set
from gmark_rdf.bench.kit import load_kit_frames
from gmark_rdf.bench.make import make_benchmark
from gmark_rdf.bench.records import load_questions
from gmark_rdf.bench.run import run_label

DEV = Path(__file__).resolve().parents[3] / "shared" / "data" / "v2vgot_real_dev"
KIT = DEV / "test_dev.jsonl.gz"

pytestmark = pytest.mark.shared_data


@pytest.fixture(scope="module")
def dev_frames() -> list[dict]:
    if not KIT.is_file():
        pytest.skip(f"real V2V-GoT-QA development sample absent at {KIT} (../shared/data)")
    return load_kit_frames(KIT)


def test_generator_reproduces_the_released_records(dev_frames: list[dict]) -> None:
    qs = generate_question_set(dev_frames)
    reference = [r for path in sorted(DEV.glob("nq*.jsonl")) for r in load_questions(path)]
    assert len(reference) == 138
    c = compare_records(qs.records, reference)
    total = c.total()
    # scene 7 frame 65 would need frame 95, which has no pose in the kit: never guessed
    assert set(c.missing) == {(5, 7, 65, "ego"), (5, 7, 65, "1")}
    assert total.matched == 136
    assert total.answers.exact_share() >= 0.985 and total.answers.other == 0
    assert total.questions.exact_share() >= 0.985 and total.questions.other == 0
    q = next(
        r.question
        for r in qs.records
        if (r.node, r.scenario_index, r.local_timestamp_index, r.asker_cav_id) == (3, 3, 44, "ego")
    )
    assert q.startswith("I am CAV_EGO at (-0.0,0.0). ")  # float32 round-off of inv(P)·P


def test_bench_make_builds_every_frame_with_questions(
    dev_frames: list[dict], tmp_path: Path
) -> None:
    m = make_benchmark(KIT, tmp_path, profile="oracle", history=5)
    c = m["counts"]
    assert c["skipped"] == {
        "no_pose": 336,
        "no_future_window": 60,
        "no_visibility": 0,
        "no_history": 0,
    }
    assert c["frames_used"] == 23 and c["questions"] == 23 * 2 * 9
    frames = {(s["scenario_index"], s["frame"]) for s in m["scenes"]}
    assert frames == {(3, f) for f in range(43, 55)} | {(7, f) for f in range(54, 65)}
    assert m["kit"]["source"]["kind"] == "real" and m["kit"]["source"]["split"] == "test"
    assert "real V2V4Real test frames, oracle detections" in run_label("gmark", m)
