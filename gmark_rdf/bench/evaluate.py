"""V2V-GoT-QA evaluator, NQ1–NQ9 (BENCHMARK.md §5): the orchestrator over ``metrics``.

    evaluate(questions, answers, *, kit_frames=None) -> Report
    answers_from_outputs(questions, outputs) -> list[AnswerRecord]
    Report.to_dict() -> {"nq1": {...}, ...};  format_report_table(report) -> str

Answers are matched to questions by (node, id) — ids restart per node as in the official files;
an answer line naming no node (no ``qa_type_id``, no question text) matches by ``id`` when that
id is unique among the questions. A missing answer, or one whose ``outputs`` is not text, is
scored as an empty / unparsable answer (no objects, zero trajectory, default classes); nothing is
dropped. Answers are read with the official evaluator's parsers (``gmark_rdf.qa.text``). Per node,
as in ``LLaVA/scripts/eval_v2v4real_3d_grounding.py``:

* NQ1, NQ2, NQ3, NQ5, NQ7 (``evaluate_notable_objects_prediction``): up to 3 objects per answer;
  greedy one-to-one matching (globally closest pair first); a pair counts at τ ∈ {0.5, 1, 2, 4} m
  iff d < τ; micro-averaged P = pairs / predicted objects, R = pairs / GT objects (empty sides
  count in the denominators); existence ("There is a" or "CAV_" in the text) P/R/F1; over all
  greedy pairs ``l2_0s`` (location error); NQ5/NQ7 also ``action_accuracy``, ``l2_3s`` (the 3 s
  waypoint) and ``l2_mean`` = (l2_0s + l2_3s) / 2.
* NQ4 (``evaluate_object_existance`` + ``evaluate_multiple_box_accuracy``): existence (object
  iff the text lacks "There is no"); localisation only on samples where both sides assert an
  object: a prediction is correct if some GT lies within d ≤ τ, a GT is found if some prediction
  lies within d ≤ τ (not one-to-one).
* NQ6: ``accuracy``: both "not notable", or both "is a notable".
* NQ8: speed / steering / joint accuracy, mean |Δindex| per part, ``action_edit_dist`` =
  mean(|Δs| + |Δd|) (official) and ``action_l1`` = that / 8 (G-MARK's "Action L1").
* NQ9: ``l2_1s`` / ``l2_2s`` / ``l2_3s`` (mean error of the first 2 / 4 / 6 waypoints), ``l2_avg``;
  collision rates when GT boxes of the future frames are known — from the records'
  ``gmark_future_gt_boxes_bev`` / ``gmark_future_ego_yaw_rad`` fields or, for records without
  them, from ``kit_frames``: waypoint i against the boxes of frame t + 5(i + 1), a 4 × 2 m box
  aligned with CAV_EGO's heading at that frame, the asker's own body skipped, first collision
  per sample; rates at 1 s / 2 s / 3 s over all samples and ``collision_rate`` = their mean.
  Deviation: the overlap test is BEV (positive area), the official one a 3D IoU > 0 with a
  1.5 m-high box at z = 0.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from gmark_rdf.bench import metrics as M
from gmark_rdf.bench.constants import (
    ACTION_L1_NORMALIZER,
    ALL_NODES,
    DISTANCE_THRESHOLDS_M,
    GROUNDING_NODES,
    MAX_ANSWER_OBJECTS,
    MOTION_NODES,
    tau_label,
)
from gmark_rdf.bench.generate import future_boxes_from_kit
from gmark_rdf.bench.kit import JsonDict, KitFrame
from gmark_rdf.bench.records import AnswerRecord, FutureBoxes, FutureGroundTruth, QARecord
from gmark_rdf.qa import text as T


@dataclass(frozen=True, slots=True, kw_only=True)
class NodeReport:
    node: int
    metrics: tuple[tuple[str, float], ...]

    def get(self, key: str) -> float:
        return dict(self.metrics)[key]


@dataclass(frozen=True, slots=True, kw_only=True)
class Report:
    nodes: tuple[NodeReport, ...]

    def node(self, n: int) -> NodeReport:
        return next(r for r in self.nodes if r.node == n)

    def to_dict(self) -> dict[str, dict[str, float]]:
        return {f"nq{r.node}": dict(r.metrics) for r in self.nodes}


# --- per-node scoring ---------------------------------------------------------------------------


def _objects(text: str | None, node: int) -> list[T.ParsedObject]:
    return T.parse_answer_objects(
        text, with_future=node in MOTION_NODES, max_objects=MAX_ANSWER_OBJECTS
    )


def _score_grounding(node: int, pairs: Sequence[tuple[QARecord, str | None]]) -> dict[str, float]:
    n_pred = n_gt = 0
    tp = dict.fromkeys(DISTANCE_THRESHOLDS_M, 0)
    gt_exists, pred_exists = [], []
    act_ok: list[bool] = []
    l2_loc: list[float] = []
    l2_fut: list[float] = []
    for q, out in pairs:
        g_obj, p_obj = _objects(q.answer, node), _objects(out, node)
        n_pred, n_gt = n_pred + len(p_obj), n_gt + len(g_obj)
        gt_exists.append(T.mentions_object(q.answer))
        pred_exists.append(T.mentions_object(out))
        matches = M.compute_greedy_matches(
            np.asarray([o.location for o in p_obj]), np.asarray([o.location for o in g_obj])
        )
        for tau in DISTANCE_THRESHOLDS_M:
            tp[tau] += sum(1 for _, _, d in matches if d < tau)
        for i, j, d in matches:
            act_ok.append(p_obj[i].action == g_obj[j].action)
            l2_loc.append(d)
            l2_fut.append(
                float(
                    np.hypot(
                        p_obj[i].future[0] - g_obj[j].future[0],
                        p_obj[i].future[1] - g_obj[j].future[1],
                    )
                )
            )
    out_m: dict[str, float] = {}
    for tau in DISTANCE_THRESHOLDS_M:
        prf = M.compute_prf(tp[tau], n_pred, tp[tau], n_gt)
        lab = tau_label(tau)
        out_m |= {
            f"precision@{lab}": prf.precision,
            f"recall@{lab}": prf.recall,
            f"f1@{lab}": prf.f1,
        }
    ex = M.compute_existence(np.asarray(gt_exists), np.asarray(pred_exists))
    out_m |= {
        "existence_precision": ex.precision,
        "existence_recall": ex.recall,
        "existence_f1": ex.f1,
        "n_predicted_objects": float(n_pred),
        "n_gt_objects": float(n_gt),
        "l2_0s": float(np.mean(l2_loc)) if l2_loc else 0.0,
        "n_matched": float(len(l2_loc)),
    }
    if node in MOTION_NODES:
        l3 = float(np.mean(l2_fut)) if l2_fut else 0.0
        out_m |= {
            "action_accuracy": float(np.mean(act_ok)) if act_ok else 0.0,
            "l2_3s": l3,
            "l2_mean": (out_m["l2_0s"] + l3) / 2,
        }
    return out_m


def _score_nq4(pairs: Sequence[tuple[QARecord, str | None]]) -> dict[str, float]:
    g_ex = np.array([T.asserts_object(q.answer) for q, _ in pairs], dtype=bool)
    p_ex = np.array([T.asserts_object(o) for _, o in pairs], dtype=bool)
    ex = M.compute_existence(g_ex, p_ex)
    out_m = {
        "existence_precision": ex.precision,
        "existence_recall": ex.recall,
        "existence_f1": ex.f1,
        "existence_accuracy": ex.accuracy,
    }
    both = [(q, o) for (q, o), ge, pe in zip(pairs, g_ex, p_ex, strict=True) if ge and pe]
    for tau in DISTANCE_THRESHOLDS_M:
        n_ok_p = n_ok_g = n_p = n_g = 0
        for q, o in both:
            g = np.asarray(T.parse_bracket_points(q.answer, MAX_ANSWER_OBJECTS))
            p = np.asarray(T.parse_bracket_points(o, MAX_ANSWER_OBJECTS))
            a, b = M.compute_any_match_counts(p, g, tau)
            n_ok_p, n_ok_g, n_p, n_g = n_ok_p + a, n_ok_g + b, n_p + len(p), n_g + len(g)
        prf = M.compute_prf(n_ok_p, n_p, n_ok_g, n_g)
        lab = tau_label(tau)
        out_m |= {
            f"precision@{lab}": prf.precision,
            f"recall@{lab}": prf.recall,
            f"f1@{lab}": prf.f1,
        }
    if not both and g_ex.any():  # objects to localise, none localised: 0, not compute_prf's
        # "nothing predicted, nothing to find" 1.0 (a system answering "There is no ..."
        # everywhere would score localisation F1 = 1)
        out_m |= {k: 0.0 for k in out_m if k.split("@")[0] in ("precision", "recall", "f1")}
    out_m["n_localized_samples"] = float(len(both))
    return out_m


def _score_nq6(pairs: Sequence[tuple[QARecord, str | None]]) -> dict[str, float]:
    ok = [T.nq6_is_correct(q.answer, o) for q, o in pairs]
    return {"accuracy": float(np.mean(ok)) if ok else 0.0}


def _score_nq8(pairs: Sequence[tuple[QARecord, str | None]]) -> dict[str, float]:
    g = np.array([T.parse_speed_steering(q.answer) for q, _ in pairs]).reshape(-1, 2)
    p = np.array([T.parse_speed_steering(o) for _, o in pairs]).reshape(-1, 2)
    if not len(g):
        return {}
    d = np.abs(g - p)
    return {
        "speed_accuracy": float(np.mean(d[:, 0] == 0)),
        "steering_accuracy": float(np.mean(d[:, 1] == 0)),
        "accuracy": float(np.mean((d == 0).all(axis=1))),
        "speed_l1": float(d[:, 0].mean()),
        "steering_l1": float(d[:, 1].mean()),
        "action_edit_dist": float(d.sum(axis=1).mean()),
        "action_l1": float(d.sum(axis=1).mean() / ACTION_L1_NORMALIZER),
    }


def _score_nq9(
    pairs: Sequence[tuple[QARecord, str | None]], boxes: dict[tuple[int, int], FutureGroundTruth]
) -> dict[str, float]:
    gts, preds, unparsable = [], [], 0
    collided: list[int] = []
    for q, o in pairs:
        g, _ = T.parse_trajectory(q.answer)
        p, ok = T.parse_trajectory(o)
        unparsable += not ok
        gts.append(g)
        preds.append(p)
        fb: FutureBoxes | None = q.future_boxes_bev
        yaws: tuple[float, ...] | None = q.future_ego_yaw_rad
        if fb is None and q.key in boxes:
            fb, yaws = boxes[q.key]
        if fb is not None:
            collided.append(
                M.compute_first_collision(p, [np.asarray(b, dtype=np.float64) for b in fb], yaws)
            )
    if not gts:
        return {}
    l2 = M.compute_l2_by_horizon(np.stack(preds), np.stack(gts))
    out_m = {f"l2_{h}": v for h, v in l2.items()}
    out_m["l2_avg"] = float(np.mean(list(l2.values())))
    out_m["n_unparsable"] = float(unparsable)
    if collided:
        c = np.asarray(collided)
        rates = {
            h: float(np.mean((c >= 0) & (c < n))) for h, n in (("1s", 2), ("2s", 4), ("3s", 6))
        }
        out_m |= {f"collision_rate_{h}": v for h, v in rates.items()}
        out_m["collision_rate"] = float(np.mean(list(rates.values())))
        out_m["n_collision_samples"] = float(len(collided))
    return out_m


# --- orchestrator -------------------------------------------------------------------------------


def answers_from_outputs(
    questions: Sequence[QARecord], outputs: Sequence[str | None]
) -> list[AnswerRecord]:
    """Answer records for outputs given in question order."""
    if len(questions) != len(outputs):
        raise ValueError("questions and outputs must have the same length")
    return [
        AnswerRecord(id=q.id, node=q.node, output=o)
        for q, o in zip(questions, outputs, strict=True)
    ]


def _match(questions: Sequence[QARecord], answers: Iterable[AnswerRecord]) -> list[str | None]:
    by_key: dict[tuple[int, int], str | None] = {}
    by_id: dict[int, str | None] = {}
    for a in answers:
        if a.node is not None:
            by_key.setdefault((a.node, a.id), a.output)
        else:
            by_id.setdefault(a.id, a.output)
    id_count: dict[int, int] = {}
    for q in questions:
        id_count[q.id] = id_count.get(q.id, 0) + 1
    out: list[str | None] = []
    for q in questions:
        if q.key in by_key:
            out.append(by_key[q.key])
        elif id_count[q.id] == 1 and q.id in by_id:
            out.append(by_id[q.id])
        else:
            out.append(None)
    return out


def answer_file_issues(questions: Sequence[QARecord], answers: Sequence[AnswerRecord]
                       ) -> dict[str, int]:
    """What :func:`evaluate` passes over silently, counted: answers repeating a question
    (the first one is scored), answers matching no question, and answers naming no node whose
    id several nodes' questions share (not scored)."""
    keys = {q.key for q in questions}
    id_count = Counter(q.id for q in questions)
    seen = Counter((a.node, a.id) for a in answers)
    return {
        "repeated": sum(n - 1 for n in seen.values()),
        "unmatched": sum(n for (node, i), n in seen.items()
                         if ((node, i) not in keys if node is not None else i not in id_count)),
        "ambiguous": sum(n for (node, i), n in seen.items() if node is None and id_count[i] > 1),
    }


def evaluate(
    questions: Sequence[QARecord],
    answers: Iterable[AnswerRecord],
    *,
    kit_frames: Iterable[JsonDict | KitFrame] | None = None,
) -> Report:
    """Scores per node present in ``questions`` (see module docstring)."""
    outputs = _match(questions, answers)
    boxes: dict[tuple[int, int], FutureGroundTruth] = {}
    if kit_frames is not None:
        boxes = future_boxes_from_kit(
            kit_frames, [q for q in questions if q.future_boxes_bev is None]
        )
    reports = []
    for node in ALL_NODES:
        pairs = [(q, o) for q, o in zip(questions, outputs, strict=True) if q.node == node]
        if not pairs:
            continue
        if node in GROUNDING_NODES:
            m = _score_grounding(node, pairs)
        elif node == 4:
            m = _score_nq4(pairs)
        elif node == 6:
            m = _score_nq6(pairs)
        elif node == 8:
            m = _score_nq8(pairs)
        else:
            m = _score_nq9(pairs, boxes)
        m["n_samples"] = float(len(pairs))
        m["n_missing_answers"] = float(sum(o is None for _, o in pairs))
        reports.append(NodeReport(node=node, metrics=tuple(m.items())))
    return Report(nodes=tuple(reports))


_TABLE_KEYS: dict[int, tuple[str, ...]] = {
    1: ("f1@0.5", "f1@1", "f1@2", "f1@4", "existence_f1"),
    2: ("f1@0.5", "f1@1", "f1@2", "f1@4", "existence_f1"),
    3: ("f1@0.5", "f1@1", "f1@2", "f1@4", "existence_f1"),
    4: ("f1@0.5", "f1@1", "f1@2", "f1@4", "existence_f1"),
    5: ("f1@2", "action_accuracy", "l2_0s", "l2_3s", "l2_mean"),
    6: ("accuracy",),
    7: ("f1@2", "action_accuracy", "l2_0s", "l2_3s", "l2_mean"),
    8: ("speed_accuracy", "steering_accuracy", "accuracy", "action_l1"),
    9: ("l2_1s", "l2_2s", "l2_3s", "l2_avg", "collision_rate"),
}


def format_report_table(report: Report) -> str:
    """One line per node: ``NQk  n=…  key=value …`` (values with 4 decimals)."""
    lines = []
    for r in report.nodes:
        m = dict(r.metrics)
        cells = [f"{k}={m[k]:.4f}" for k in _TABLE_KEYS[r.node] if k in m]
        lines.append(f"NQ{r.node}  n={int(m['n_samples'])}  " + "  ".join(cells))
    return "\n".join(lines)
