"""Evaluator: hand-computed scores per node, edge cases, and reference round trips."""

from __future__ import annotations

import random

import pytest
from bench_kits import moving_kit, scenario_kit

from gmark_rdf.bench.evaluate import (
    answer_file_issues,
    answers_from_outputs,
    evaluate,
    format_report_table,
)
from gmark_rdf.bench.generate import generate_questions
from gmark_rdf.bench.records import AnswerRecord, QARecord
from gmark_rdf.qa import text as T


def rec(
    node: int,
    rid: int,
    answer: str,
    *,
    question: str | None = None,
    asker: str = "ego",
    boxes: tuple | None = None,
) -> QARecord:
    q = question or T.question_text(node, asker=asker, location=(0.0, 0.0), te6="[]")
    return QARecord(
        id=rid,
        node=node,
        question=q,
        answer=answer,
        scenario_index=0,
        local_timestamp_index=rid,
        global_timestamp_index=rid,
        asker_cav_id=asker,
        future_boxes_bev=boxes,
    )


def score(questions: list[QARecord], outputs: list[str | None]) -> dict[str, dict[str, float]]:
    return evaluate(questions, answers_from_outputs(questions, outputs)).to_dict()


def test_grounding_strict_threshold_micro_average_and_empty_sides() -> None:
    qs = [
        rec(1, 0, T.answer_nq1([(0.0, 0.0), (10.0, 0.0)])),
        rec(1, 1, T.answer_nq1([(5.0, 5.0)])),
        rec(1, 2, T.answer_nq1([])),
    ]
    outs = [
        T.answer_nq1([(0.5, 0.0), (10.0, 1.5)]),  # d = 0.5 exactly and 1.5
        T.answer_nq1([]),  # empty prediction, 1 GT missed
        T.answer_nq1([(3.0, 3.0)]),  # prediction without GT
    ]
    m = score(qs, outs)["nq1"]
    # 3 predictions, 3 GT; pairs counted: τ=0.5: 0 (strict), τ=1: 1, τ=2: 2, τ=4: 2
    assert m["precision@0.5"] == 0.0 and m["recall@0.5"] == 0.0 and m["f1@0.5"] == 0.0
    assert m["precision@1"] == pytest.approx(1 / 3) and m["recall@1"] == pytest.approx(1 / 3)
    assert m["f1@2"] == pytest.approx(2 / 3) and m["f1@4"] == pytest.approx(2 / 3)
    # existence: GT exists in 0, 1; predicted in 0, 2 -> TP 1, FP 1, FN 1
    assert (m["existence_precision"], m["existence_recall"], m["existence_f1"]) == (0.5, 0.5, 0.5)
    assert m["n_samples"] == 3 and m["n_predicted_objects"] == 3 and m["n_gt_objects"] == 3


def test_grounding_duplicate_gt_is_one_to_one() -> None:
    qs = [rec(2, 0, T.answer_nq2([(1.0, 1.0), (1.0, 1.0)]))]
    m = score(qs, [T.answer_nq2([(1.0, 1.0)])])["nq2"]
    assert (m["precision@0.5"], m["recall@0.5"]) == (1.0, 0.5)


def test_nq4_any_match_non_strict_and_existence_rule() -> None:
    qs = [
        rec(4, 0, T.answer_nq4([(0.0, 0.0), (0.0, 0.0)])),  # duplicate GT
        rec(4, 1, T.answer_nq4([(5.0, 0.0)])),
        rec(4, 2, T.answer_nq4([])),
        rec(4, 3, T.answer_nq4([(9.0, 9.0)])),
    ]
    outs = [
        T.answer_nq4([(0.5, 0.0)]),  # d = 0.5: counts at τ = 0.5 (≤), finds both GT
        "There is no notable object.",  # FN: not localised
        T.answer_nq4([(1.0, 1.0)]),  # FP
        "something (9,9) unparsable",  # asserts an object (no "There is no"), point parses
    ]
    m = score(qs, outs)["nq4"]
    assert m["existence_precision"] == pytest.approx(2 / 3)
    assert m["existence_recall"] == pytest.approx(2 / 3)
    assert m["existence_accuracy"] == 0.5
    assert m["n_localized_samples"] == 2
    # τ = 0.5: predictions 2/2 correct, GT 3/3 found
    assert (m["precision@0.5"], m["recall@0.5"], m["f1@0.5"]) == (1.0, 1.0, 1.0)


def test_nq5_motion_metrics_on_greedy_pairs() -> None:
    gt = [
        T.MovingObject(location=(10.0, 0.0), action=0, future=(20.0, 0.0)),
        T.MovingObject(location=(30.0, 0.0), action=3, future=(30.0, 0.0)),
    ]
    pred = [
        T.MovingObject(location=(10.0, 1.0), action=0, future=(23.0, 4.0)),
        T.MovingObject(location=(33.0, 4.0), action=1, future=(30.0, 0.0)),
    ]
    m = score([rec(5, 0, T.answer_nq5(gt))], [T.answer_nq5(pred)])["nq5"]
    assert m["action_accuracy"] == 0.5
    assert m["l2_0s"] == pytest.approx((1.0 + 5.0) / 2)
    assert m["l2_3s"] == pytest.approx((5.0 + 0.0) / 2)
    assert m["l2_mean"] == pytest.approx((3.0 + 2.5) / 2)
    assert m["f1@2"] == 0.5 and m["n_matched"] == 2


def test_nq6_accuracy() -> None:
    notable = T.answer_nq6(other_cav="1", location=(1, 1), action=0, future=(2, 2), is_notable=True)
    plain = T.answer_nq6(other_cav="1", location=(1, 1), action=0, future=(2, 2), is_notable=False)
    qs = [rec(6, 0, notable), rec(6, 1, plain), rec(6, 2, plain)]
    assert score(qs, [notable, notable, "garbage"])["nq6"]["accuracy"] == pytest.approx(1 / 3)


def test_nq8_accuracies_and_action_l1() -> None:
    qs = [rec(8, 0, T.answer_nq8(1, 2)), rec(8, 1, T.answer_nq8(3, 0))]
    m = score(qs, [T.answer_nq8(1, 2), T.answer_nq8(2, 4)])["nq8"]
    assert (m["speed_accuracy"], m["steering_accuracy"], m["accuracy"]) == (0.5, 0.5, 0.5)
    assert (m["speed_l1"], m["steering_l1"]) == (0.5, 2.0)
    assert m["action_l1"] == pytest.approx((0 + 5) / 2 / 8)
    m = score(qs, [None, "???"])["nq8"]  # defaults: stop (4), straight (2)
    assert m["speed_l1"] == pytest.approx((3 + 1) / 2)


def test_nq9_l2_unparsable_and_collision() -> None:
    gt_traj = [(5.0 * i, 0.0) for i in range(1, 7)]
    no_boxes = tuple(() for _ in range(6))
    blocker = tuple(((15.0, 0.0, 4.0, 2.0, 0.0),) if i == 2 else () for i in range(6))
    qs = [
        rec(9, 0, T.answer_nq9(gt_traj), boxes=blocker),
        rec(9, 1, T.answer_nq9(gt_traj), boxes=no_boxes),
    ]
    shifted = [(x, y + 3.0) for x, y in gt_traj]
    m = score(qs, [T.answer_nq9(gt_traj), T.answer_nq9(shifted)])["nq9"]
    assert m["l2_1s"] == m["l2_2s"] == m["l2_3s"] == m["l2_avg"] == pytest.approx(1.5)
    # sample 0 hits the blocker at waypoint 2 (1.5 s): counted from the 2 s horizon on
    assert (m["collision_rate_1s"], m["collision_rate_2s"], m["collision_rate_3s"]) == (
        0.0,
        0.5,
        0.5,
    )
    assert m["collision_rate"] == pytest.approx(1 / 3)
    m = score(qs[1:], ["no trajectory"])["nq9"]  # zero trajectory
    assert m["n_unparsable"] == 1
    assert m["l2_1s"] == pytest.approx((5 + 10) / 2)


def test_nq9_without_boxes_reports_no_collision_keys() -> None:
    m = score([rec(9, 0, T.answer_nq9([(1.0, 0.0)] * 6))], [None])["nq9"]
    assert "collision_rate" not in m and m["n_missing_answers"] == 1


def test_matching_by_node_and_id_and_missing_answers() -> None:
    qs = [
        rec(1, 0, T.answer_nq1([(1.0, 1.0)])),
        rec(4, 0, T.answer_nq4([(2.0, 2.0)])),
        rec(4, 1, T.answer_nq4([(3.0, 3.0)])),
    ]
    answers = [
        AnswerRecord(id=0, node=4, output=T.answer_nq4([(2.0, 2.0)])),
        AnswerRecord(id=1, node=None, output=T.answer_nq4([(3.0, 3.0)])),
        AnswerRecord(id=0, node=None, output="ambiguous id, ignored"),
    ]
    rep = evaluate(qs, answers).to_dict()
    assert rep["nq1"]["n_missing_answers"] == 1 and rep["nq1"]["f1@4"] == 0.0
    assert rep["nq4"]["n_missing_answers"] == 0 and rep["nq4"]["f1@0.5"] == 1.0
    assert answer_file_issues(qs, answers) == {"repeated": 0, "unmatched": 0, "ambiguous": 1}
    more = [*answers, answers[0], AnswerRecord(id=7, node=4, output="no such question"),
            AnswerRecord(id=9, node=None, output="nor this")]
    assert answer_file_issues(qs, more) == {"repeated": 1, "unmatched": 2, "ambiguous": 1}
    assert evaluate(qs, more).to_dict() == rep  # the first answer is scored, the rest ignored


def test_nq4_localisation_is_zero_when_objects_were_there_but_none_asserted() -> None:
    qs = [rec(4, 0, T.answer_nq4([(2.0, 2.0)])), rec(4, 1, T.answer_nq4([]))]
    silent = score(qs, [T.answer_nq4([]), T.answer_nq4([])])["nq4"]
    assert silent["n_localized_samples"] == 0 and silent["f1@0.5"] == 0.0
    assert silent["recall@4"] == 0.0 and silent["existence_recall"] == 0.0
    nothing_there = [rec(4, 0, T.answer_nq4([])), rec(4, 1, T.answer_nq4([]))]
    assert score(nothing_there, [T.answer_nq4([])] * 2)["nq4"]["f1@0.5"] == 1.0


@pytest.mark.parametrize("rules", ["official", "corrected"])
def test_reference_answers_score_perfectly(rules: str) -> None:
    qs = generate_questions(
        scenario_kit() + moving_kit(36, first_scene=2, first_global=37), rules=rules
    )
    rep = evaluate(qs, answers_from_outputs(qs, [q.answer for q in qs]))
    d = rep.to_dict()
    assert sorted(d) == [f"nq{n}" for n in range(1, 10)]
    for node in ("nq1", "nq2", "nq3", "nq5", "nq7"):
        assert d[node]["f1@0.5"] == 1.0 and d[node]["existence_f1"] == 1.0, node
    for node in ("nq5", "nq7"):
        assert d[node]["action_accuracy"] == 1.0 and d[node]["l2_mean"] == 0.0
    assert d["nq4"]["f1@0.5"] == 1.0 and d["nq4"]["existence_f1"] == 1.0
    assert d["nq6"]["accuracy"] == 1.0
    assert d["nq8"]["accuracy"] == 1.0 and d["nq8"]["action_l1"] == 0.0
    assert d["nq9"]["l2_avg"] == 0.0 and "collision_rate" in d["nq9"]
    assert "NQ9" in format_report_table(rep)


def test_shuffled_and_perturbed_answers_degrade() -> None:
    qs = generate_questions(moving_kit(40), rules="official")
    ref = evaluate(qs, answers_from_outputs(qs, [q.answer for q in qs])).to_dict()
    outs = [q.answer for q in qs]
    rng = random.Random(0)
    shuffled = outs[:]
    for node in range(1, 10):
        idx = [i for i, q in enumerate(qs) if q.node == node]
        perm = idx[:]
        rng.shuffle(perm)
        for i, j in zip(idx, perm, strict=True):
            shuffled[i] = outs[j]
    shuf = evaluate(qs, answers_from_outputs(qs, shuffled)).to_dict()
    assert shuf["nq4"]["f1@0.5"] < ref["nq4"]["f1@0.5"]
    assert shuf["nq9"]["l2_avg"] > 0.5

    # shift every point by 0.7 m in x: lost at τ = 0.5, kept at τ = 1
    def shift(text: str) -> str:
        return T._POINT_RE.sub(lambda m: f"({float(m.group(1)) + 0.7:.1f},{m.group(2)})", text)

    pert = evaluate(qs, answers_from_outputs(qs, [shift(o) for o in outs])).to_dict()
    for node in ("nq1", "nq2"):
        assert pert[node]["f1@0.5"] == 0.0 < pert[node]["f1@1"] == ref[node]["f1@1"] == 1.0, node
    # a shifted point may still land within 0.5 m of another GT object (CAV_1 and its body)
    for node in ("nq4", "nq5", "nq7"):
        assert pert[node]["f1@0.5"] < 0.1 and pert[node]["f1@1"] > 0.9, node
    assert pert["nq9"]["l2_3s"] == pytest.approx(0.7, abs=0.06)
