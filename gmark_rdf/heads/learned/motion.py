"""Learned Q5/Q7 head: each notable object's 3 s position and action, the kinematic rule corrected.

The rule (``heads.motion``) moves a row at constant velocity — its reported velocity, else its
track's, standing still below 1 m/s — and classifies the action on that future. This head keeps
the rule as its base and learns what the rule gets wrong from the temporal cues: in a reference
direction θ (the row's chain heading, ``kg.temporal``; the box yaw when it barely moves) two
gradient-boosted regressors predict the *residual* 3 s displacement along and across θ from ψ(h)
(reported and chain velocities, speed, chain age, turn rate, class, box, confidence, support, the
row's place relative to the asker) and the rule's own displacement. A residual regresses to 0
where the trees know nothing, so the head falls back to the rule instead of to a prior learned
in simulation; a row with no motion cue at all (no velocity, no track) keeps the rule's standing
still. The action is the rule's unless a classifier over the same features is at least
``action_threshold`` sure of another (chosen on a validation split). Another CAV's body follows
that CAV's shared plan (``heads.motion``), as the labels do.

Training rows: every object of a reference NQ5 answer matched to a table row within 2 m (other
CAVs left out); targets: its reference 3 s position minus the rule's, rotated by −θ.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gmark_rdf.heads.learned.features import compute_psi
from gmark_rdf.heads.learned.forest import TreeEnsemble, TreeStack
from gmark_rdf.heads.motion import MotionConfig, RowPredictor, compute_row_futures
from gmark_rdf.heads.objects import ObjectTable
from gmark_rdf.kg.features import COLUMNS as PSI
from gmark_rdf.kg.model import EnrichedKG
from gmark_rdf.qa.classes import compute_action
from gmark_rdf.scene.model import FloatArray

EXTRA = (
    "asker_is_ego",
    "is_cav_body",
    "cv_along_m",
    "cv_across_m",
    "track_along_m",
    "track_across_m",
    "rule_along_m",
    "rule_across_m",
    "rule_action",
    "has_motion_cue",
)
FEATURES: tuple[str, ...] = (*PSI, *EXTRA)
HORIZON_S = 3.0
NEVER = 1.01
_COL = {c: i for i, c in enumerate(PSI)}
_RULE = MotionConfig()


@dataclass(frozen=True, slots=True, kw_only=True)
class MotionModel:
    along: TreeEnsemble  # residual along θ
    across: TreeEnsemble  # residual across θ
    action: TreeEnsemble
    action_threshold: float = NEVER
    #: the three ensembles scored together (they read the same rows)
    trees: TreeStack = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "trees", TreeStack((self.along, self.across, self.action)))


@dataclass(frozen=True, slots=True, kw_only=True)
class MotionRows:
    """Features of some rows and the rule's prediction for them."""

    x: FloatArray  # (N, len(FEATURES))
    theta: FloatArray  # (N,) reference direction
    rule_future: FloatArray  # (N, 2) the rule's 3 s position
    rule_action: np.ndarray  # (N,) the rule's action class
    has_cue: np.ndarray  # (N,) bool: a reported velocity or a track


def compute_motion_rows(table: ObjectTable, kg: EnrichedKG | None, rows: list[int]) -> MotionRows:
    """The rows' features and the rule's prediction (``heads.motion`` with its defaults)."""
    n = len(rows)
    psi = compute_psi(table, kg)[rows] if rows else np.empty((0, len(PSI)))
    theta = np.arctan2(psi[:, _COL["sin_heading"]], psi[:, _COL["cos_heading"]])
    c, s = np.cos(theta), np.sin(theta)

    def rotate(dx: FloatArray, dy: FloatArray) -> tuple[FloatArray, FloatArray]:
        return dx * c + dy * s, -dx * s + dy * c

    cv = rotate(HORIZON_S * psi[:, _COL["vx_mps"]], HORIZON_S * psi[:, _COL["vy_mps"]])
    tr = rotate(HORIZON_S * psi[:, _COL["track_vx_mps"]], HORIZON_S * psi[:, _COL["track_vy_mps"]])
    futures = compute_row_futures(table, rows, _RULE)
    rule_future = futures[:, -1]
    rule_action = np.array(
        [compute_action(table.xy[k], f) for k, f in zip(rows, futures, strict=True)],
        dtype=np.int64,
    )
    base = table.xy[rows].reshape(n, 2)
    rule = rotate(rule_future[:, 0] - base[:, 0], rule_future[:, 1] - base[:, 1])
    has_cue = (psi[:, _COL["has_velocity"]] > 0) | (psi[:, _COL["history_len"]] > 0)
    extra = np.column_stack(
        [
            np.full(n, float(table.asker.role == "ego")),
            [float(bool(table.body_of and table.body_of[k])) for k in rows],
            cv[0],
            cv[1],
            tr[0],
            tr[1],
            rule[0],
            rule[1],
            rule_action.astype(np.float64),
            has_cue.astype(np.float64),
        ]
    )
    return MotionRows(
        x=np.hstack([psi, extra.reshape(n, len(EXTRA))]),
        theta=theta,
        rule_future=rule_future,
        rule_action=rule_action,
        has_cue=has_cue,
    )


def predict_futures(model: MotionModel, m: MotionRows) -> tuple[FloatArray, np.ndarray]:
    """(N, 2) 3 s positions and (N,) action classes."""
    if not len(m.x):
        return np.empty((0, 2)), np.empty(0, dtype=np.int64)
    along_r, across_r, action_r = model.trees.raw(m.x)
    along, across = model.along.predict_from_raw(along_r), model.across.predict_from_raw(across_r)
    c, s = np.cos(m.theta), np.sin(m.theta)
    residual = np.column_stack([along * c - across * s, along * s + across * c])
    future = m.rule_future + np.where(m.has_cue[:, None], residual, 0.0)
    p = model.action.proba_from_raw(action_r)
    labels = np.asarray(model.action.classes if model.action.classes else range(p.shape[1]))
    k = p.argmax(axis=1)
    sure = p[np.arange(len(k)), k] >= model.action_threshold
    action = np.where(sure, labels[k], m.rule_action).astype(np.int64)
    return future, action


def residual_targets(future: FloatArray, m: MotionRows) -> tuple[FloatArray, FloatArray]:
    """Reference 3 s positions as (along, across) residuals to the rule's in each row's θ frame."""
    d = future - m.rule_future
    c, s = np.cos(m.theta), np.sin(m.theta)
    return d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c


def fit_motion(
    x: FloatArray, along: FloatArray, across: FloatArray, action: np.ndarray, seed: int
) -> MotionModel:
    """The residual regressors and the action classifier (threshold set on validation data by
    the trainer). The regressors minimise the absolute error: the metric is a mean of Euclidean
    distances, and a few turning or mismatched rows with 15-20 m residuals pulled the
    squared-error fit off the typical row (on the recipe's validation split the mean 3 s error of
    the matched rows was 3.69 m for the rule, 3.69 m for the squared-error fit, 3.32 m for this
    one)."""
    from sklearn.ensemble import HistGradientBoostingClassifier, HistGradientBoostingRegressor

    from gmark_rdf.heads.learned.forest import fit_classifier, from_sklearn

    def reg(y: FloatArray) -> TreeEnsemble:
        est = HistGradientBoostingRegressor(
            loss="absolute_error",
            max_iter=200,
            learning_rate=0.05,
            max_leaf_nodes=7,
            min_samples_leaf=20,
            l2_regularization=1.0,
            early_stopping=False,
            random_state=seed,
        )
        return from_sklearn(est.fit(x, y), x[:2000])

    clf = HistGradientBoostingClassifier(
        max_iter=40,
        learning_rate=0.1,
        max_leaf_nodes=15,
        min_samples_leaf=20,
        l2_regularization=1.0,
        early_stopping=False,
        random_state=seed,
    )
    return MotionModel(
        along=reg(along), across=reg(across), action=fit_classifier(clf, x, action)
    )


def learned_motion_predictor(model: MotionModel, kg: EnrichedKG | None) -> RowPredictor:
    """The model as the motion head's row predictor (``heads.motion.RowPredictor``)."""

    def predict(table: ObjectTable, rows: list[int]) -> list[tuple[tuple[float, float], int]]:
        future, action = predict_futures(model, compute_motion_rows(table, kg, rows))
        return [((float(f[0]), float(f[1])), int(a)) for f, a in zip(future, action, strict=True)]

    return predict
