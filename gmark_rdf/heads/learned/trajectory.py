"""Learned Q9 head: keep the plan unless the KG predicts a conflict on it.

The reference answer of NQ9 is the asker's own driven future, which the question states as its
plan: copying the plan scores L2 ≈ 0 (a property of the benchmark, not skill), and what is left
to judge is the collision rate. The rule (``heads.trajectory``) holds the plan back whenever a
predicted object comes within the gap on the path. This head learns when that is worth it: a
gradient-boosted classifier estimates the probability that the plan itself collides (the official
check: the 4 × 2 m ego box at each 0.5 s waypoint against the ground-truth boxes of that frame)
from the predicted obstacles (their gaps to the plan along and across it, how many are in the
corridor) and the plan's speed; the plan is held back only when that probability reaches a
threshold chosen on a validation split (collision rate first, then L2). With no training
sample where holding back avoided a collision, the threshold is above 1 and the plan is kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gmark_rdf.heads.learned.forest import TreeEnsemble
from gmark_rdf.heads.trajectory import TrajectoryInputs
from gmark_rdf.scene.model import FloatArray

FEATURES: tuple[str, ...] = (
    "plan_speed_mps",
    "plan_length_m",
    "min_gap_m",
    "min_gap_waypoint",
    "n_in_corridor",
    "held_back",
    "max_hold_m",
    "asker_is_ego",
)
CORRIDOR_M = 2.0
NO_OBSTACLE_M = 100.0
NEVER = 1.01  # a threshold no probability reaches


@dataclass(frozen=True, slots=True, kw_only=True)
class TrajectoryModel:
    collision: TreeEnsemble
    threshold: float = NEVER


def compute_trajectory_row(inputs: TrajectoryInputs, asker_is_ego: bool) -> FloatArray:
    """(len(FEATURES),) features of the NQ9 rule's inputs (``heads.trajectory``)."""
    start, plan6, held6 = inputs.start, inputs.plan, inputs.held
    obstacles_at_waypoints = inputs.obstacles
    steps = np.diff(np.vstack([start, plan6]), axis=0)
    length = float(np.hypot(steps[:, 0], steps[:, 1]).sum())
    if len(obstacles_at_waypoints):
        gaps = np.linalg.norm(obstacles_at_waypoints - plan6[None], axis=2)  # (J, 6)
        j, w = np.unravel_index(int(np.argmin(gaps)), gaps.shape)
        min_gap, at = float(gaps[j, w]), float(w)
        corridor = int((gaps.min(axis=1) < CORRIDOR_M).sum())
    else:
        min_gap, at, corridor = NO_OBSTACLE_M, -1.0, 0
    hold = float(np.max(np.linalg.norm(plan6 - held6, axis=1)))
    return np.array(
        [length / 3.0, length, min_gap, at, float(corridor), float(hold > 1e-6), hold,
         float(asker_is_ego)]
    )


def fit_trajectory(x: FloatArray, collides: np.ndarray, seed: int) -> TreeEnsemble:
    from sklearn.ensemble import HistGradientBoostingClassifier

    from gmark_rdf.heads.learned.forest import fit_classifier

    est = HistGradientBoostingClassifier(
        max_iter=40, learning_rate=0.1, max_leaf_nodes=8, min_samples_leaf=10,
        l2_regularization=1.0, early_stopping=False, random_state=seed,
    )
    return fit_classifier(est, x, collides)


def collision_probability(model: TrajectoryModel, rows: FloatArray) -> FloatArray:
    """(N,) P(the plan collides) of feature rows (N, F)."""
    p = model.collision.predict_proba(rows)
    classes = list(model.collision.classes) or [0, 1]
    out: FloatArray = p[:, classes.index(1)] if 1 in classes else np.zeros(len(rows))
    return out


def predict_hold(model: TrajectoryModel, row: FloatArray) -> bool:
    """Hold the plan back (gap keeping) for this row?"""
    return bool(collision_probability(model, row[None])[0] >= model.threshold)
