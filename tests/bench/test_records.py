"""Question / answer file I/O and error reporting."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from bench_kits import scenario_kit

from gmark_rdf.bench.generate import generate_questions
from gmark_rdf.bench.records import (
    load_answers,
    load_questions,
    record_to_dict,
    save_answers,
    save_questions,
)
from gmark_rdf.errors import InputError


def test_round_trip_keeps_every_field(tmp_path: Path) -> None:
    qs = generate_questions(scenario_kit())
    save_questions(qs, tmp_path / "q.json")
    back = load_questions(tmp_path / "q.json")
    assert back == qs
    raw = json.loads((tmp_path / "q.json").read_text())
    nq7 = next(d for d in raw if d["qa_type_id"] == 17)
    assert nq7["has_nearby_cav"] == {"10": False, "20": False, "30": True, "40": True, "50": True}
    assert nq7["conversations"][0]["from"] == "human" and nq7["conversations"][1]["from"] == "gpt"
    nq1 = raw[0]
    assert list(nq1)[:8] == [
        "id",
        "conversations",
        "scenario_index",
        "local_timestamp_index",
        "global_timestamp_index",
        "qa_sub_type",
        "distance_to_waypoint",
        "future_time",
    ]
    assert "suggested_speed_idx" not in nq1 and "gmark_future_gt_boxes_bev" not in nq1


def test_official_record_without_qa_type_id_is_recognised(tmp_path: Path) -> None:
    d = record_to_dict(generate_questions(scenario_kit())[0])
    del d["qa_type_id"]
    d["has_nearby_detection"] = {"10": False}  # unknown fields are kept
    (tmp_path / "q.json").write_text(json.dumps([d]))
    rec = load_questions(tmp_path / "q.json")[0]
    assert rec.node == 1 and ("has_nearby_detection", {"10": False}) in rec.extras


def test_bad_question_files_name_record_and_field(tmp_path: Path) -> None:
    good = record_to_dict(generate_questions(scenario_kit())[0])
    bad = dict(good, asker_cav_id="cav7", cav_ego_lidar_pose=[1.0, 2.0])
    (tmp_path / "q.json").write_text(json.dumps([good, bad]))
    with pytest.raises(InputError) as err:
        load_questions(tmp_path / "q.json")
    pointers = {p.pointer for p in err.value.problems}
    assert pointers == {"/1/asker_cav_id", "/1/cav_ego_lidar_pose"}
    (tmp_path / "q.json").write_text(json.dumps([good, good]))
    with pytest.raises(InputError, match="duplicate id 0 in NQ1"):
        load_questions(tmp_path / "q.json")
    (tmp_path / "q.json").write_text("{not json")
    with pytest.raises(InputError, match="not valid JSON"):
        load_questions(tmp_path / "q.json")
    (tmp_path / "q.json").write_text(json.dumps({"id": 0}))
    with pytest.raises(InputError, match="JSON array"):
        load_questions(tmp_path / "q.json")
    with pytest.raises(InputError, match="no such file"):
        load_questions(tmp_path / "missing.json")


def test_answers_jsonl(tmp_path: Path) -> None:
    qs = generate_questions(scenario_kit())
    save_answers(qs[:2], ["a", "b"], tmp_path / "a.jsonl")
    answers = load_answers(tmp_path / "a.jsonl")
    assert [(a.id, a.node, a.output) for a in answers] == [(0, 1, "a"), (1, 1, "b")]
    (tmp_path / "b.jsonl").write_text('{"id": 3, "outputs": 5}\n\n{"id": 4}\n')
    assert [(a.id, a.node, a.output) for a in load_answers(tmp_path / "b.jsonl")] == [
        (3, None, None),
        (4, None, None),
    ]
    (tmp_path / "c.jsonl").write_text('{"id": 3, "outputs": "x"}\nnope\n')
    with pytest.raises(InputError, match="line 2 is not JSON"):
        load_answers(tmp_path / "c.jsonl")
    (tmp_path / "d.jsonl").write_text('{"outputs": "x"}\n')
    with pytest.raises(InputError) as err:
        load_answers(tmp_path / "d.jsonl")
    assert err.value.problems[0].pointer == "/0/id"
