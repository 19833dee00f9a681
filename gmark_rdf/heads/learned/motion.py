"""Learned Q5/Q7 head: each notable object's 3 s position and action from its temporal cues.

For a row of the asker's table (a KG hypothesis, a fused object or a detection), a reference
direction θ is its chain heading (``kg.temporal``: the direction of its track velocity, the box
yaw when it barely moves). Two gradient-boosted regressors predict the 3 s displacement along and
across θ from ψ(h) — reported and chain velocities, speed, chain age, turn rate, class, box,
confidence, support and the row's place relative to the asker — and a classifier predicts the
official action class (moving forward, turning left/right, staying). The answer's location is
the context's (the predicted NQ4 answer), the future is location + R(θ)·(along, across). Another
CAV's body still follows that CAV's shared plan (``heads.motion``), as the labels do.

Training rows: every object of a reference NQ5 answer matched to a table row within 2 m (other
CAVs left out); targets: its reference 3 s position minus the row's position, rotated by −θ.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gmark_rdf.heads.learned.features import compute_psi
from gmark_rdf.heads.learned.forest import TreeEnsemble
from gmark_rdf.heads.motion import RowPredictor
from gmark_rdf.heads.objects import ObjectTable
from gmark_rdf.kg.features import COLUMNS as PSI
from gmark_rdf.kg.model import EnrichedKG
from gmark_rdf.scene.model import FloatArray

EXTRA = ("asker_is_ego", "cv_along_m", "cv_across_m", "track_along_m", "track_across_m")
FEATURES: tuple[str, ...] = (*PSI, *EXTRA)
HORIZON_S = 3.0
_COL = {c: i for i, c in enumerate(PSI)}


@dataclass(frozen=True, slots=True, kw_only=True)
class MotionModel:
    along: TreeEnsemble
    across: TreeEnsemble
    action: TreeEnsemble


def compute_motion_rows(
    table: ObjectTable, kg: EnrichedKG | None, rows: list[int]
) -> tuple[FloatArray, FloatArray]:
    """(len(rows), len(FEATURES)) features and (len(rows),) reference headings θ of ``rows``."""
    psi = compute_psi(table, kg)[rows] if rows else np.empty((0, len(PSI)))
    theta = np.arctan2(psi[:, _COL["sin_heading"]], psi[:, _COL["cos_heading"]])
    c, s = np.cos(theta), np.sin(theta)

    def rotate(vx: FloatArray, vy: FloatArray) -> tuple[FloatArray, FloatArray]:
        return HORIZON_S * (vx * c + vy * s), HORIZON_S * (-vx * s + vy * c)

    cv = rotate(psi[:, _COL["vx_mps"]], psi[:, _COL["vy_mps"]])
    tr = rotate(
        np.nan_to_num(psi[:, _COL["track_vx_mps"]]), np.nan_to_num(psi[:, _COL["track_vy_mps"]])
    )
    extra = np.column_stack(
        [np.full(len(rows), float(table.asker.role == "ego")), cv[0], cv[1], tr[0], tr[1]]
    )
    return np.hstack([psi, extra.reshape(len(rows), len(EXTRA))]), theta


def predict_futures(
    model: MotionModel, x: FloatArray, theta: FloatArray, xy: FloatArray
) -> tuple[FloatArray, np.ndarray]:
    """(N, 2) 3 s positions and (N,) action classes of rows at ``xy`` with features ``x``."""
    along, across = model.along.predict(x), model.across.predict(x)
    c, s = np.cos(theta), np.sin(theta)
    future = xy + np.column_stack([along * c - across * s, along * s + across * c])
    return future, model.action.predict(x).astype(np.int64)


def displacement_targets(
    future: FloatArray, xy: FloatArray, theta: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Reference 3 s positions as (along, across) displacements in each row's θ frame."""
    d = future - xy
    c, s = np.cos(theta), np.sin(theta)
    return d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c


def fit_motion(
    x: FloatArray, along: FloatArray, across: FloatArray, action: np.ndarray, seed: int
) -> MotionModel:
    from sklearn.ensemble import HistGradientBoostingClassifier, HistGradientBoostingRegressor

    from gmark_rdf.heads.learned.forest import fit_classifier, from_sklearn

    def reg(y: FloatArray) -> TreeEnsemble:
        est = HistGradientBoostingRegressor(
            max_iter=100,
            learning_rate=0.1,
            max_leaf_nodes=15,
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
        x, theta = compute_motion_rows(table, kg, rows)
        future, action = predict_futures(model, x, theta, table.xy[rows])
        return [((float(f[0]), float(f[1])), int(a)) for f, a in zip(future, action, strict=True)]

    return predict
