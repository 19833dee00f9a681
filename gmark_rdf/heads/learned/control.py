"""Learned Q8 head: speed and steering classes from the asker's plan and the obstacles on it.

The label is the official classifier run on the asker's true 3 s future, which the question
states as its plan: the rule (``heads.control``: the classifier on the plan, held back behind
predicted obstacles) is close to exact. Two gradient-boosted classifiers read the plan's own
classifier inputs (mean 0.5 s displacement length and angle in the asker's frame, per-step
speeds), the rule's classes with and without gap keeping, and the nearest predicted obstacle
gap on the plan, and predict the classes — so they can only improve on the rule where the
labels disagree with it systematically (the asker's heading, obstacles).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gmark_rdf.heads.control import ControlInputs
from gmark_rdf.heads.learned.forest import TreeEnsemble
from gmark_rdf.scene.model import FloatArray

FEATURES: tuple[str, ...] = (
    "mean_step_m",
    "mean_step_angle_deg",
    *(f"step{k}_m" for k in range(6)),
    "lateral_3s_m",
    "rule_speed",
    "rule_steering",
    "held_speed",
    "held_steering",
    "held_back",
    "min_obstacle_gap_m",
    "n_obstacles",
    "asker_is_ego",
)
NO_OBSTACLE_M = 100.0
NEVER = 1.01  # a probability no pick reaches: the rule's class stands


@dataclass(frozen=True, slots=True, kw_only=True)
class ControlModel:
    """Two classifiers; each overrides the rule's class (the gap-kept plan's) only where its own
    pick is at least that likely (thresholds chosen on a validation split; ``NEVER``: keep the
    rule)."""

    speed: TreeEnsemble
    steering: TreeEnsemble
    speed_threshold: float = NEVER
    steering_threshold: float = NEVER


def compute_control_row(inputs: ControlInputs, asker_is_ego: bool) -> FloatArray:
    """(len(FEATURES),) features of the NQ8 rule's inputs (``heads.control``)."""
    own_plan, rule, held = inputs.own_plan, inputs.rule, inputs.held
    plan_xy, obstacles_at_waypoints = inputs.plan, inputs.obstacles
    steps = np.diff(np.vstack([np.zeros(2), own_plan]), axis=0)
    mean = steps.mean(axis=0)
    if len(obstacles_at_waypoints):
        gap = float(np.min(np.linalg.norm(obstacles_at_waypoints - plan_xy[None], axis=2)))
    else:
        gap = NO_OBSTACLE_M
    return np.array(
        [
            float(np.hypot(*mean)),
            math.degrees(math.atan2(mean[1], mean[0])),
            *np.hypot(steps[:, 0], steps[:, 1]),
            float(own_plan[-1, 1]),
            float(rule[0]),
            float(rule[1]),
            float(held[0]),
            float(held[1]),
            float(inputs.held_back),
            gap,
            float(len(obstacles_at_waypoints)),
            float(asker_is_ego),
        ]
    )


def fit_control(x: FloatArray, speed: np.ndarray, steering: np.ndarray, seed: int) -> ControlModel:
    from sklearn.ensemble import HistGradientBoostingClassifier

    from gmark_rdf.heads.learned.forest import fit_classifier

    def clf(y: np.ndarray) -> TreeEnsemble:
        est = HistGradientBoostingClassifier(
            max_iter=60,
            learning_rate=0.1,
            max_leaf_nodes=8,
            min_samples_leaf=10,
            l2_regularization=1.0,
            early_stopping=False,
            random_state=seed,
        )
        return fit_classifier(est, x, y)

    return ControlModel(speed=clf(speed), steering=clf(steering))


def compute_picks(ens: TreeEnsemble, rows: FloatArray) -> tuple[np.ndarray, FloatArray]:
    """(N,) most probable class and (N,) its probability."""
    p = ens.predict_proba(rows)
    labels = np.asarray(ens.classes if ens.classes else range(p.shape[1]))
    k = p.argmax(axis=1)
    return labels[k], p[np.arange(len(rows)), k]


def override(rule: np.ndarray, pick: np.ndarray, confidence: FloatArray, thr: float) -> np.ndarray:
    """The model's pick where it is at least ``thr`` likely, else the rule's class."""
    out: np.ndarray = np.where(confidence >= thr, pick, rule)
    return out


def predict_control(model: ControlModel, row: FloatArray, held: tuple[int, int]) -> tuple[int, int]:
    """The classes: the rule's ``held`` unless a model is confident enough of another."""
    out = []
    for ens, thr, rule in (
        (model.speed, model.speed_threshold, held[0]),
        (model.steering, model.steering_threshold, held[1]),
    ):
        if thr > 1.0:  # no probability reaches it (NEVER): the rule's class, trees unasked
            out.append(rule)
            continue
        pick, conf = compute_picks(ens, row[None])
        out.append(int(override(np.array([rule]), pick, conf, thr)[0]))
    return out[0], out[1]
