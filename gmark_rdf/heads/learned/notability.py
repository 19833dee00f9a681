"""Learned Q6 head: is the other CAV one of the asker's notable objects?

The label is the other CAV's *box* among the asker's notable objects (BENCHMARK.md §4), and a box
of it exists only when the asker annotated it. The rule (``heads.notability``) inserts the CAV at
its stated location and runs the Q4 rule; this head adds what the KG knows about that box: is
there a hypothesis at the CAV's location, did the asker detect it, how confident, how many
candidates are closer to the asker's plan. One gradient-boosted classifier; notable iff
p ≥ 0.5 (the accuracy-optimal cut of a calibrated probability).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gmark_rdf.heads.candidates import compute_future_samples
from gmark_rdf.heads.learned.forest import TreeEnsemble
from gmark_rdf.heads.objects import ObjectTable
from gmark_rdf.scene.model import FloatArray

FEATURES: tuple[str, ...] = (
    "rule_notable",
    "cav_dx_m",
    "cav_dy_m",
    "cav_longitudinal_m",
    "cav_lateral_m",
    "cav_plan_distance_m",
    "cav_behind_ego_x",
    "n_rows_closer_to_plan",
    "detected",
    "detected_by_asker",
    "detection_confidence",
    "detection_gap_m",
    "asker_is_ego",
)
DETECTION_RADIUS_M = 2.0


@dataclass(frozen=True, slots=True, kw_only=True)
class NotabilityModel:
    ensemble: TreeEnsemble
    threshold: float = 0.5


def compute_notability_row(
    table: ObjectTable, cav_xy: FloatArray, rule_notable: bool
) -> FloatArray:
    """(len(FEATURES),) features of the other CAV at ``cav_xy`` seen from the table's asker."""
    a = table.asker
    rel = np.asarray(cav_xy, dtype=np.float64) - a.xy
    c, s = np.cos(a.yaw_rad), np.sin(a.yaw_rad)
    te = compute_future_samples(a)
    plan_d = float(np.min(np.linalg.norm(te - cav_xy, axis=1)))
    if len(table):
        row_d = np.min(np.linalg.norm(table.xy[:, None, :] - te[None], axis=2), axis=1)
        gaps = np.linalg.norm(table.xy - cav_xy, axis=1)
        near = gaps >= DETECTION_RADIUS_M
        closer = int(((row_d < plan_d) & near & (table.confidence >= 0.3)).sum())
        k = int(np.argmin(gaps))
        detected = gaps[k] < DETECTION_RADIUS_M
    else:
        closer, detected, k = 0, False, -1
    return np.array(
        [
            float(rule_notable),
            rel[0],
            rel[1],
            rel[0] * c + rel[1] * s,
            -rel[0] * s + rel[1] * c,
            plan_d,
            float(cav_xy[0] < a.xy[0]),
            float(closer),
            float(detected),
            float(detected and bool(table.visible[k])),
            float(table.confidence[k]) if detected else 0.0,
            float(gaps[k]) if detected else DETECTION_RADIUS_M,
            float(a.role == "ego"),
        ]
    )


def fit_notability(x: FloatArray, y: np.ndarray, seed: int) -> NotabilityModel:
    from sklearn.ensemble import HistGradientBoostingClassifier

    from gmark_rdf.heads.learned.forest import fit_classifier

    est = HistGradientBoostingClassifier(
        max_iter=60,
        learning_rate=0.1,
        max_leaf_nodes=8,
        min_samples_leaf=20,
        l2_regularization=1.0,
        early_stopping=False,
        random_state=seed,
    )
    return NotabilityModel(ensemble=fit_classifier(est, x, y))


def predict_notable(model: NotabilityModel, row: FloatArray) -> bool:
    return bool(model.ensemble.predict_proba(row[None])[0, 1] >= model.threshold)
