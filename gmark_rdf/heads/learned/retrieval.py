"""Learned Q1–Q4 head: one model over ψ(h) accepts and ranks the label rule's candidates.

The traceable part stays the rule's (``gmark_rdf.heads.candidates``): under the answer
semantics it lists, per task, more candidates than the answer holds — notable rows within
``CANDIDATES.candidate_radius_m`` of the asker's plan (Q1/Q3/Q4), the occluder sweep's picks
(Q2) — down to a low confidence. One gradient-boosted classifier, shared by the four tasks,
scores each (candidate, task) row: ψ(h) (confidence, support, per-agent visibility,
uncertainty, disagreement, distances to the path, relations, temporal cues), the task one-hot,
the candidate's rank in the rule's list (among all and among confident rows), its rule
distance, whether the rule itself would answer it, and the asker. The answer to a task is its
candidates scoring at least the task's threshold (chosen on a validation split), at most 3, best
first, in sentence order. Every answer object is still a hypothesis row (IRI, support).

NQ5 (where the notable objects will be) lists the objects its context, the predicted NQ4, names;
each is one-to-one matched to a reference object there, however far, so an object NQ4 only
just accepted costs NQ5 a false pair *and* metres of L2. The NQ5 threshold ``thresholds["q5"]``
(at least Q4's, chosen on the same out-of-fold probabilities against the NQ5 references: of the
thresholds within ``bench.train.NQ5_F1_SLACK`` of the best one-to-one F1, the one whose official
greedy pairs lie nearest on average) marks the Q4 candidates below it as doubtful, and the NQ5
head leaves them out (``doubtful_rows``).

Training labels: a candidate is positive for a task when it is matched (greedy nearest, < 2 m)
to an object of that task's reference answer.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from gmark_rdf.heads.candidates import (
    CandidateConfig,
    Candidates,
    compute_candidates,
    rule_answer,
    sentence_order,
)
from gmark_rdf.heads.learned.features import compute_psi
from gmark_rdf.heads.learned.forest import TreeEnsemble
from gmark_rdf.heads.objects import ObjectTable
from gmark_rdf.kg.features import COLUMNS as PSI
from gmark_rdf.kg.model import EnrichedKG
from gmark_rdf.qa.geometry import MAX_ANSWER_OBJECTS
from gmark_rdf.qa.rules import Rules
from gmark_rdf.scene.model import FloatArray

TASKS = ("q1", "q2", "q3", "q4")
CANDIDATES = CandidateConfig(min_confidence=0.05, candidate_radius_m=14.0, max_candidates=6)
RULE_MIN_CONFIDENCE = CandidateConfig().min_confidence
EXTRA = (
    *(f"task_{t}" for t in TASKS),
    "rank",
    "rank_confident",
    "list_distance_m",
    "rule_pick",
    "n_listed",
    "n_listed_confident",
    "asker_is_ego",
    "is_cav_body",
    "asker_dx_m",
    "asker_dy_m",
)
FEATURES: tuple[str, ...] = (*PSI, *EXTRA)
MATCH_M = 2.0


@dataclass(frozen=True, slots=True, kw_only=True)
class TaskRows:
    """Candidate rows of one task and their feature matrix."""

    rows: tuple[int, ...]
    x: FloatArray  # (len(rows), len(FEATURES))


def compute_task_rows(
    table: ObjectTable, kg: EnrichedKG | None, rules: Rules
) -> dict[str, TaskRows]:
    """The candidates of every task for the table's asker, with their features."""
    cand = compute_candidates(table, rules, CANDIDATES)
    psi = compute_psi(table, kg)
    picks = {t: set(rule_answer(table, cand, t, CandidateConfig())) for t in TASKS}
    out: dict[str, TaskRows] = {}
    for task in TASKS:
        rows, dist = _listed(cand, task, table)
        out[task] = TaskRows(rows=tuple(rows), x=_matrix(table, psi, task, rows, dist, picks[task]))
    return out


def _listed(cand: Candidates, task: str, table: ObjectTable) -> tuple[list[int], list[float]]:
    if task == "q2":
        rows = list(cand.occluders)
        return rows, [float(np.hypot(*(table.xy[k] - cand.viewpoint))) for k in rows]
    return list(cand.notable), list(cand.notable_distance_m)


def _matrix(
    table: ObjectTable,
    psi: FloatArray,
    task: str,
    rows: list[int],
    dist: list[float],
    picks: set[int],
) -> FloatArray:
    n = len(rows)
    x = np.empty((n, len(FEATURES)))
    if n == 0:
        return x
    x[:, : len(PSI)] = psi[rows]
    # the extra columns of ~10 rows as Python floats (the same values: one subtraction each)
    task_of = [float(task == t) for t in TASKS]
    confidence = np.asarray(table.confidence, np.float64)[rows].tolist()
    conf = [c >= RULE_MIN_CONFIDENCE for c in confidence]
    n_conf, ego, body = float(sum(conf)), float(table.asker.role == "ego"), table.body_of
    ax, ay = np.asarray(table.asker.xy, np.float64).tolist()
    rank_conf = -1  # the row's rank among the confident rows
    extra = []
    at = table.xy[rows].tolist()
    for i, (k, ok, d, (px, py)) in enumerate(zip(rows, conf, dist, at, strict=True)):
        rank_conf += ok
        extra.append(
            [*task_of, i, rank_conf if ok else -1, d, float(k in picks), n, n_conf, ego,
             float(bool(body and body[k])), px - ax, py - ay]
        )
    x[:, len(PSI) :] = extra
    return x


@dataclass(frozen=True, slots=True, kw_only=True)
class RetrievalModel:
    """The shared acceptance model and each task's threshold on its probability."""

    ensemble: TreeEnsemble
    thresholds: Mapping[str, float]


def compute_acceptance(
    model: RetrievalModel, task_rows: dict[str, TaskRows]
) -> dict[str, FloatArray]:
    """(len(rows),) acceptance probability of each task's candidates, all tasks in one ensemble
    call (a row's probability is its own: the tasks' rows are simply stacked)."""
    xs = [tr.x for tr in task_rows.values()]
    p = model.ensemble.predict_proba(np.vstack(xs))[:, 1] if any(map(len, xs)) else np.empty(0)
    out: dict[str, FloatArray] = {}
    start = 0
    for task, x in zip(task_rows, xs, strict=True):
        out[task] = p[start : start + len(x)]
        start += len(x)
    return out


def select_learned(
    model: RetrievalModel,
    table: ObjectTable,
    task_rows: dict[str, TaskRows],
    acceptance: Mapping[str, FloatArray] | None = None,
) -> dict[str, list[int]]:
    """Rows answering each task: candidates with p ≥ the task's threshold, the 3 most probable,
    in sentence order (``acceptance``: the tasks' ``compute_acceptance``, when known)."""
    p_of = acceptance if acceptance is not None else compute_acceptance(model, task_rows)
    out: dict[str, list[int]] = {}
    for task, tr in task_rows.items():
        if not tr.rows:
            out[task] = []
            continue
        p = p_of[task]
        order = sorted(range(len(tr.rows)), key=lambda i: (-p[i], i))
        keep = [tr.rows[i] for i in order if p[i] >= model.thresholds[task]][:MAX_ANSWER_OBJECTS]
        out[task] = sentence_order(table, keep)
    return out


def doubtful_rows(model: RetrievalModel, q4: TaskRows, p: FloatArray | None = None) -> set[int]:
    """Q4 candidate rows whose acceptance probability (``p``, when known) is below the NQ5
    threshold (none when the model has no NQ5 threshold)."""
    thr = model.thresholds.get("q5")
    if thr is None or not q4.rows:
        return set()
    p = compute_acceptance(model, {"q4": q4})["q4"] if p is None else p
    return {row for row, pk in zip(q4.rows, p, strict=True) if pk < thr}


def fit_retrieval(x: FloatArray, y: np.ndarray, seed: int) -> TreeEnsemble:
    """The shared acceptance classifier (scikit-learn, exported as trees)."""
    from sklearn.ensemble import HistGradientBoostingClassifier

    from gmark_rdf.heads.learned.forest import fit_classifier

    est = HistGradientBoostingClassifier(
        max_iter=100,
        learning_rate=0.1,
        max_leaf_nodes=15,
        min_samples_leaf=20,
        l2_regularization=1.0,
        early_stopping=False,
        random_state=seed,
    )
    return fit_classifier(est, x, y)


def match_labels(
    points: FloatArray, reference: list[tuple[float, float]], radius_m: float = MATCH_M
) -> np.ndarray:
    """(len(points),) 1 where a candidate point is matched to a reference object: greedy, closest
    pair first, one-to-one, closer than ``radius_m``."""
    y = np.zeros(len(points), dtype=np.int64)
    if len(points) == 0 or not reference:
        return y
    ref = np.asarray(reference, dtype=np.float64)
    d = np.linalg.norm(np.asarray(points)[:, None, :] - ref[None, :, :], axis=2)
    used_p: set[int] = set()
    used_r: set[int] = set()
    for flat in np.argsort(d, axis=None, kind="stable"):
        i, j = divmod(int(flat), len(ref))
        if d[i, j] >= radius_m:
            break
        if i not in used_p and j not in used_r:
            used_p.add(i)
            used_r.add(j)
            y[i] = 1
    return y
