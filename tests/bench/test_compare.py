"""Generated vs released records: exact / within one rounding step / other."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest
from bench_kits import scenario_kit

from gmark_rdf.bench.compare import (
    EXACT,
    OTHER,
    WITHIN_STEP,
    classify_text,
    compare_records,
    question_head,
)
from gmark_rdf.bench.generate import generate_questions
from gmark_rdf.bench.records import QARecord, save_questions
from gmark_rdf.cli.main import main


@pytest.mark.parametrize(
    ("reference", "generated", "kind", "zero_only"),
    [
        ("There is a car at (1.0,2.0). ", "There is a car at (1.0,2.0). ", EXACT, False),
        ("There is a car at (-0.0,0.0). ", "There is a car at (0.0,0.0). ", WITHIN_STEP, True),
        ("at (-3.4,0.7)", "at (-3.5,0.7)", WITHIN_STEP, False),
        ("at (-0.0,0.7)", "at (0.0,0.8)", WITHIN_STEP, False),
        ("at (-3.4,0.7)", "at (-3.6,0.7)", OTHER, False),  # two steps
        ("at (1.0,2.0). ", "at (1.0,2.0,3.0). ", OTHER, False),
        (
            "There is a car at (1.0,2.0) visible",
            "There is a car at (1.0,2.0) invisible",
            OTHER,
            False,
        ),
        ("speed 12", "speed 13", WITHIN_STEP, False),  # integers: one step is 1
    ],
)
def test_classify_text(reference: str, generated: str, kind: str, zero_only: bool) -> None:
    assert classify_text(reference, generated) == (kind, zero_only)


def test_question_head_stops_at_the_first_question_mark() -> None:
    assert question_head("I am CAV_1 at (1.0,2.0). Where? Context: x?") == (
        "I am CAV_1 at (1.0,2.0). Where"
    )


def _tweak(r: QARecord, answer: str | None = None, question: str | None = None) -> QARecord:
    return replace(r, answer=answer or r.answer, question=question or r.question)


def test_compare_records_counts_per_node_and_lists_differences() -> None:
    ours = generate_questions(scenario_kit())
    nq4_ego = next(r for r in ours if r.node == 4 and r.asker_cav_id == "ego")
    nq1_cav1 = next(r for r in ours if r.node == 1 and r.asker_cav_id == "1")
    zero = nq4_ego.question.replace("(0.0,0.0)", "(-0.0,0.0)", 1)
    assert zero != nq4_ego.question
    reference = [
        _tweak(nq4_ego, question=zero + "Context: whatever the model said?"),
        _tweak(nq1_cav1, answer="There is no notable object visible to you."),
        replace(nq1_cav1, local_timestamp_index=99),  # not generated
        nq4_ego,  # repeats a key
    ]
    c = compare_records(ours, reference)
    total = c.total()
    assert (total.reference, total.matched, c.duplicates) == (3, 2, 1)
    assert c.missing == ((1, 0, 99, "1"),)
    assert (c.nodes[4].questions.within_step, c.nodes[4].questions.sign_of_zero) == (1, 1)
    assert c.nodes[4].answers.exact == 1
    assert (c.nodes[1].answers.other, c.nodes[1].questions.exact) == (1, 1)
    assert [(d.node, d.text, d.kind) for d in c.differences] == [
        (4, "question", WITHIN_STEP),
        (1, "answer", OTHER),
    ]
    d = c.to_dict()
    assert d["total"]["answers"]["exact"] == 1 and len(d["differences"]) == 2


def test_cli_compare(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ours = generate_questions(scenario_kit())
    save_questions(ours, tmp_path / "ours.json")
    ref = tmp_path / "nq4.jsonl"
    ref.write_text(
        "\n".join(
            json.dumps({k: v for k, v in json.loads(json.dumps(d)).items() if k != "qa_type_id"})
            for d in json.loads((tmp_path / "ours.json").read_text())
            if d["qa_type_id"] == 14
        )
    )
    args = ["bench", "compare", "--questions", str(tmp_path / "ours.json"), "--records", str(ref)]
    assert main([*args, "--out", str(tmp_path / "c.json")]) == 0
    out = capsys.readouterr().out
    assert "NQ4" in out and "100.0%" in out
    report = json.loads((tmp_path / "c.json").read_text())
    assert report["total"]["answers"] == {
        "exact": 2,
        "within_step": 0,
        "sign_of_zero": 0,
        "other": 0,
        "exact_share": 1.0,
    }
