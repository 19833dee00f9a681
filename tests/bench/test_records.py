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
from gmark_rdf.qa.text import infer_node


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
    for text in ("{not json", "[" * 100_000 + "]" * 100_000):  # the second was a traceback
        (tmp_path / "q.json").write_text(text)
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


def test_release_layout_variants_are_read(tmp_path: Path) -> None:
    """What a real release plausibly ships: JSON Lines questions, gzip, a BOM, string ids,
    answers as one JSON array; all read as the plain layout."""
    import gzip

    qs = generate_questions(scenario_kit())[:4]
    dicts = [record_to_dict(q) for q in qs]
    variants = {
        "lines.json": "".join(json.dumps(d) + "\n" for d in dicts).encode(),
        "q.json.gz": gzip.compress(json.dumps(dicts).encode()),
        "bom.json": b"\xef\xbb\xbf" + json.dumps(dicts).encode(),
        "strid.json": json.dumps([dict(d, id=str(d["id"])) for d in dicts]).encode(),
    }
    for name, data in variants.items():
        (tmp_path / name).write_bytes(data)
        assert load_questions(tmp_path / name) == qs, name
    answers = [{"id": str(q.id), "qa_type_id": 10 + q.node, "outputs": q.answer} for q in qs]
    (tmp_path / "a.json").write_text(json.dumps(answers, indent=1))
    (tmp_path / "a_bom.jsonl").write_bytes(
        b"\xef\xbb\xbf" + "".join(json.dumps(a) + "\n" for a in answers).encode())
    for name in ("a.json", "a_bom.jsonl"):
        got = load_answers(tmp_path / name)
        assert [(a.id, a.node, a.output) for a in got] == [(q.id, q.node, q.answer) for q in qs]


def test_errors_name_the_file(tmp_path: Path) -> None:
    bad = dict(record_to_dict(generate_questions(scenario_kit())[0]), scenario_index="x")
    (tmp_path / "q.json").write_text(json.dumps([bad]))
    with pytest.raises(InputError, match=r"q\.json: question record 0"):
        load_questions(tmp_path / "q.json")
    with pytest.raises(InputError, match="cannot be read"):
        load_questions(tmp_path)  # a folder
    (tmp_path / "a.jsonl").write_text('{"outputs": "x"}\n')
    with pytest.raises(InputError, match=r"a\.jsonl: answer line 1"):
        load_answers(tmp_path / "a.jsonl")


def test_nq7_fields_tell_nq7_from_nq5_when_the_context_is_a_prediction(tmp_path: Path) -> None:
    qs = generate_questions(scenario_kit())
    nq7 = record_to_dict(next(q for q in qs if q.node == 7))
    del nq7["qa_type_id"]
    turn = nq7["conversations"][0]
    # the NQ6 sentence of the context is the model's prediction: here it is missing
    turn["value"] = turn["value"].replace(" is a not notable object", "").replace(
        " is a notable object", "")
    assert infer_node(turn["value"]) == 5  # the text alone says NQ5
    (tmp_path / "q.json").write_text(json.dumps([nq7]))
    assert load_questions(tmp_path / "q.json")[0].node == 7
