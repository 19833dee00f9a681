"""Answering a (frame, asker)'s nine questions in graph-of-thoughts order with the heads.

    HeadsConfig                     every head's configuration, rule or learned
    answer_node(node, question, view, cfg, cache) -> answer text
    answer_chain(questions, view_for, cfg) -> {node: (question asked, answer)}

Each question's context is rebuilt from *this chain's predicted* parent answers
(``qa.chain``); a head reads only the question text and the evidence a method built for it (a
``MethodView``: the object table, and the KG if the method has one) — never reference answers.
``gmark bench run`` and the service's Q5–Q9 answers both run this chain.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from gmark_rdf.heads import control, motion, notability, trajectory
from gmark_rdf.heads.learned.control import compute_control_row, predict_control
from gmark_rdf.heads.learned.model_file import HeadModels
from gmark_rdf.heads.learned.motion import FEATURES as MOTION_FEATURES
from gmark_rdf.heads.learned.motion import compute_motion_rows, predict_futures
from gmark_rdf.heads.learned.notability import compute_notability_row, predict_notable
from gmark_rdf.heads.learned.retrieval import FEATURES as RETRIEVAL_FEATURES
from gmark_rdf.heads.learned.retrieval import (
    RetrievalModel,
    TaskRows,
    compute_acceptance,
    compute_task_rows,
    doubtful_rows,
    select_learned,
)
from gmark_rdf.heads.learned.trajectory import compute_trajectory_row, predict_hold
from gmark_rdf.heads.motion import MotionConfig
from gmark_rdf.heads.notability import NotabilityConfig
from gmark_rdf.heads.objects import MethodView, ObjectTable
from gmark_rdf.heads.retrieval import RetrievalConfig, answer_points, select_rows, without_flagged
from gmark_rdf.heads.trajectory import GapConfig
from gmark_rdf.kg.features import TRUST
from gmark_rdf.qa import text as T
from gmark_rdf.qa.chain import PARENTS, chain_context

HEAD_KINDS = ("learned", "rules")
_RETRIEVAL_FORMAT: Mapping[str, Callable[[Sequence[Sequence[float]]], str]] = {
    "q1": T.answer_nq1,
    "q2": T.answer_nq2,
    "q3": T.answer_nq3,
    "q4": T.answer_nq4,
}


@dataclass(frozen=True, slots=True, kw_only=True)
class HeadsConfig:
    """Configuration of every head (alternatives live here, not in extra heads): the rule heads,
    or the learned ones of ``models`` (a head the file lacks answers by its rule)."""

    retrieval: RetrievalConfig = field(default_factory=RetrievalConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)
    gap: GapConfig = field(default_factory=GapConfig)
    heads: str = "rules"  # "learned": the models of ``models`` where they exist, else the rules
    models: HeadModels | None = None
    #: features a learned head does not get (an ablation): each is its training median
    masked: frozenset[str] = frozenset()
    #: the heads use the KG's trust (``kg.trust``): the Q1–Q4 rule candidates leave out the
    #: hypotheses that conflict with the ego's free space, the learned heads get the trust ψ
    #: columns and their Q1–Q4 answers leave those hypotheses out too; False: the rule
    #: candidates and learned answers keep them, the learned heads get those columns masked to
    #: their training medians (``gmark bench trust``'s *without trust*)
    trust: bool = True

    def __post_init__(self) -> None:
        if self.heads not in HEAD_KINDS:
            raise ValueError(f"heads must be one of {HEAD_KINDS}, got {self.heads!r}")

    @property
    def notability(self) -> NotabilityConfig:
        return NotabilityConfig(retrieval=self.retrieval)


def _learned(cfg: HeadsConfig) -> HeadModels | None:
    return cfg.models if cfg.heads == "learned" else None


def _masked(cfg: HeadsConfig) -> frozenset[str]:
    """The features a learned head does not get: the ablation's, and trust's when it is off."""
    return cfg.masked if cfg.trust else cfg.masked | frozenset(TRUST)


def mask_features(
    x: np.ndarray, head: str, names: Sequence[str], models: HeadModels, masked: frozenset[str]
) -> np.ndarray:
    """``x`` with the ``masked`` columns set to their training medians (an ablation)."""
    if not masked or not len(x):
        return x
    cols = [i for i, n in enumerate(names) if n in masked]
    med = models.median_row(head)
    if not cols or not len(x):
        return x
    if med is None:
        raise ValueError(f"the {head} model has no training medians to ablate features with")
    out = x.copy()
    out[:, cols] = med[cols]
    return out


def _trusted(rows: list[int], view: MethodView, cfg: HeadsConfig) -> list[int]:
    """The learned retrieval's ``rows`` without the hypotheses that conflict with the ego's free
    space (with trust). The flag is among its features, but the models were fitted on clean
    scenes, where a flagged hypothesis is rare and real, so the trees keep most ghosts (README,
    "Misbehaving partners and trust"); they are left out after the ranking, so on clean scenes
    the answers stay the trees' own."""
    if not cfg.trust or view.kg is None:
        return rows
    flagged = view.kg.conflicts_ego_free_space
    return [k for k in rows if k >= len(flagged) or not flagged[k]]


def retrieval_rows(
    node: int, view: MethodView, cfg: HeadsConfig, cache: dict[str, object]
) -> list[int]:
    """Rows of ``view.table`` answering NQ1–NQ4 ``node``, in sentence order (learned or rule
    head); ``cache`` is per view: the candidates are computed once for the four tasks."""
    task = f"q{node}"
    models = _learned(cfg)
    if models is not None and models.retrieval is not None:
        if "rows" not in cache:
            rows_of = compute_task_rows(view.table, view.kg, cfg.retrieval.rules)
            cache["rows"] = {
                t: replace(
                    tr, x=mask_features(tr.x, "retrieval", RETRIEVAL_FEATURES, models, _masked(cfg))
                )
                for t, tr in rows_of.items()
            }
        task_rows: dict[str, TaskRows] = cache["rows"]  # type: ignore[assignment]
        p = _acceptance(models.retrieval, task_rows, cache)
        rows = select_learned(models.retrieval, view.table, {task: task_rows[task]}, p)[task]
        return _trusted(rows, view, cfg)
    if "rule_rows" not in cache:
        table = view.table
        if cfg.trust and view.kg is not None:
            table = without_flagged(table, np.flatnonzero(view.kg.conflicts_ego_free_space))
        cache["rule_rows"] = select_rows(table, tuple(_RETRIEVAL_FORMAT), cfg.retrieval)
    rule_rows: dict[str, list[int]] = cache["rule_rows"]  # type: ignore[assignment]
    return rule_rows[task]


def _doubtful(view: MethodView, cfg: HeadsConfig, cache: dict[str, object]) -> set[int]:
    """Rows the learned retrieval only just accepted for Q4 (below its NQ5 threshold)."""
    models = _learned(cfg)
    if models is None or models.retrieval is None or "q5" not in models.retrieval.thresholds:
        return set()
    retrieval_rows(4, view, cfg, cache)  # fills cache["rows"]
    task_rows: dict[str, TaskRows] = cache["rows"]  # type: ignore[assignment]
    p = _acceptance(models.retrieval, task_rows, cache)
    return doubtful_rows(models.retrieval, task_rows["q4"], p["q4"])


def _acceptance(
    model: RetrievalModel, task_rows: dict[str, TaskRows], cache: dict[str, object]
) -> dict[str, np.ndarray]:
    """The view's acceptance probabilities of every task's candidates, computed once."""
    if "acceptance" not in cache:
        cache["acceptance"] = compute_acceptance(model, task_rows)
    p: dict[str, np.ndarray] = cache["acceptance"]  # type: ignore[assignment]
    return p


def _retrieval(node: int, view: MethodView, cfg: HeadsConfig, cache: dict[str, object]) -> str:
    rows = retrieval_rows(node, view, cfg, cache)
    points = answer_points(view.table, rows, cfg.retrieval)
    return _RETRIEVAL_FORMAT[f"q{node}"]([xy for xy, _ in points])


def _motion_predictor(
    view: MethodView, cfg: HeadsConfig, cache: dict[str, object]
) -> motion.RowPredictor | None:
    """The learned motion head as a row predictor of ``view``'s table; a row's prediction is its
    own (its features and trees only), so each row is predicted once per view, for NQ5, NQ7 and
    NQ9 alike (``cache``: the view's)."""
    models = _learned(cfg)
    if models is None or models.motion is None:
        return None
    model, masked = models.motion, _masked(cfg)
    known: dict[int, tuple[tuple[float, float], int]] = cache.setdefault(  # type: ignore[assignment]
        "motion", {}
    )

    def compute(table: ObjectTable, rows: list[int]) -> list[tuple[tuple[float, float], int]]:
        m = compute_motion_rows(table, view.kg, rows)
        m = replace(m, x=mask_features(m.x, "motion", MOTION_FEATURES, models, masked))
        future, action = predict_futures(model, m)
        return [((float(f[0]), float(f[1])), int(a)) for f, a in zip(future, action, strict=True)]

    def predict(table: ObjectTable, rows: list[int]) -> list[tuple[tuple[float, float], int]]:
        if table is not view.table:  # another table's rows: nothing known of them
            return compute(table, rows)
        missing = list(dict.fromkeys(k for k in rows if k not in known))
        if missing:
            known.update(zip(missing, compute(table, missing), strict=True))
        return [known[k] for k in rows]

    return predict


def answer_node(
    node: int,
    question: str,
    view: MethodView,
    cfg: HeadsConfig,
    cache: dict[str, object] | None = None,
) -> str:
    """The answer text of one question (its context already from the predicted parents);
    ``cache`` is per view (the Q1–Q4 candidates are computed once)."""
    q, table = question, view.table
    cache = {} if cache is None else cache
    if node <= 4:
        return _retrieval(node, view, cfg, cache)
    if node == 5:
        return motion.answer_nq5(
            table, q, cfg.motion, _motion_predictor(view, cfg, cache), _doubtful(view, cfg, cache)
        )
    models = _learned(cfg)
    if node == 6:
        decide = None
        if models is not None and models.notability is not None:
            nm = models.notability

            def decide(t: ObjectTable, other: notability.OtherCav, rule: bool) -> bool:
                return predict_notable(nm, compute_notability_row(t, other.xy, rule))

        return notability.answer_nq6(table, q, cfg.notability, decide)
    if node == 7:
        return motion.answer_nq7(table, q, cfg.motion, _motion_predictor(view, cfg, cache))
    if node == 8:
        pick = None
        if models is not None and models.control is not None:
            cm, ego = models.control, table.asker.role == "ego"

            def pick(inputs: control.ControlInputs) -> tuple[int, int]:
                return predict_control(cm, compute_control_row(inputs, ego), inputs.held)

        return control.answer_nq8(table, q, cfg.gap, pick)
    hold = None
    if models is not None and models.trajectory is not None:
        tm, ego = models.trajectory, table.asker.role == "ego"

        def hold(inputs: trajectory.TrajectoryInputs) -> bool:
            return predict_hold(tm, compute_trajectory_row(inputs, ego))

    predictor = _motion_predictor(view, cfg, cache)
    return trajectory.answer_nq9(table, cfg.gap, cfg.motion, hold, predictor)


def answer_chain(
    questions: Mapping[int, str],
    view_for: Callable[[str], MethodView],
    cfg: HeadsConfig,
    caches: dict[int, dict[str, object]] | None = None,
) -> dict[int, tuple[str, str]]:
    """Answer ``questions`` ({node: question text}; contexts are rebuilt here) in chain order.

    ``view_for(question)`` gives the evidence for a question (a method keys it on the asker
    location and plan the question states); views are reused for equal questions' keys by the
    caller. NQ8's context phrase names the asker's plan, taken from the question's own text.
    ``caches`` ({id(view): cache}, filled here) lets a caller reuse what the heads computed."""
    preds: dict[int, str] = {}
    asked: dict[int, tuple[str, str]] = {}
    caches = {} if caches is None else caches
    for node in sorted(questions):
        parents = [preds.get(p, "") for p in PARENTS[node]]
        q = questions[node]
        if PARENTS[node]:
            q = chain_context(node, q, parents, plan_text=control.find_plan_text(q) or "")
        view = view_for(q)
        out = answer_node(node, q, view, cfg, caches.setdefault(id(view), {}))
        preds[node] = out
        asked[node] = (q, out)
    return asked
