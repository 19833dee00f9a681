"""Feature bank ψ(h) = state ⊕ motion ⊕ φ_temporal ⊕ φ_prov ⊕ φ_vis ⊕ φ_unc ⊕ φ_dis ⊕ φ_trust ⊕
φ_plan, with named columns (φ_trust: ``kg.trust``'s trust and its free-space flag).

Visibility and planning features are relative to an *asker* (the agent whose question is being
answered), so the bank is computed per (scene, asker). Three views select columns:

* ``retrieval`` (Q1–Q4): everything;
* ``motion`` (Q5/Q7/Q9): state, motion cues, uncertainty and the asker-relative plan terms;
* ``scene_action`` (Q6/Q8): one row per (scene, asker) aggregating the hypotheses near its plan.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np

from gmark_rdf.kg.config import EnrichmentConfig
from gmark_rdf.kg.model import EnrichedKG, Status, Visibility
from gmark_rdf.scene.model import CLASSES, FloatArray

STATE: Final = (
    "x_m",
    "y_m",
    "range_from_ego_m",
    "length_m",
    "width_m",
    "cos_yaw",
    "sin_yaw",
    *(f"class_{c}" for c in CLASSES),
)
MOTION: Final = ("vx_mps", "vy_mps", "speed_mps", "has_velocity", "history_len")
TEMPORAL: Final = (
    "track_age_s",
    "track_vx_mps",
    "track_vy_mps",
    "track_speed_mps",
    "cos_heading",
    "sin_heading",
    "turn_rate_rad_s",
)
PROV: Final = (
    "n_support",
    "n_agents",
    "ego_supported",
    "partner_only",
    "cooperative",
    "is_candidate",
    "confidence",
    "max_obs_confidence",
)
VIS: Final = (
    "asker_visible",
    "asker_occluded",
    "asker_uncertain",
    "n_agents_visible",
    "n_agents_occluded",
)
UNC: Final = ("uncertainty", "spread_m")
DIS: Final = ("disagreement", "class_conflict", "free_space_conflict")
TRUST: Final = ("trust", "conflicts_ego_free_space")
PLAN: Final = (
    "asker_distance_m",
    "asker_longitudinal_m",
    "asker_lateral_m",
    "path_distance_m",
    "path_time_s",
    "near_trajectory",
    "path_relevant",
    "relevance",
    "asker_coincides",
)
COLUMNS: Final = STATE + MOTION + TEMPORAL + PROV + VIS + UNC + DIS + TRUST + PLAN
VIEWS: Final[dict[str, tuple[str, ...]]] = {
    "retrieval": COLUMNS,
    "motion": STATE + MOTION + TEMPORAL + UNC + PLAN,
}
SCENE_ACTION: Final = (
    "n_hypotheses",
    "n_near_trajectory",
    "n_path_relevant",
    "n_hidden_near_trajectory",
    "min_path_distance_m",
    "min_ahead_distance_m",
    "closest_ahead_speed_mps",
    "asker_speed_mps",
    "plan_length_m",
    "plan_heading_change_rad",
    "plan_lateral_m",
)
_NO_PATH_M = 1e3


@dataclass(frozen=True, slots=True, kw_only=True)
class FeatureTable:
    """(H, F) features with their column names."""

    columns: tuple[str, ...]
    values: FloatArray

    def view(self, name: str) -> FeatureTable:
        cols = VIEWS[name]
        idx = [self.columns.index(c) for c in cols]
        return FeatureTable(columns=cols, values=self.values[:, idx])

    def column(self, name: str) -> FloatArray:
        return self.values[:, self.columns.index(name)]


def compute_features(
    kg: EnrichedKG, asker_id: str, cfg: EnrichmentConfig | None = None
) -> FeatureTable:
    """ψ(h) for every hypothesis of ``kg`` relative to the agent ``asker_id``.

    ``cfg`` is the enrichment configuration ``kg`` was built with: its relevance radius scales
    the asker-relative ``relevance`` column as the stage's r_h does for the ego."""
    cfg = cfg or EnrichmentConfig()
    a = kg.agent_index(asker_id)
    h = kg.hypotheses
    ev = kg.evidence
    n = len(h)
    onehot = np.zeros((n, len(CLASSES)))
    onehot[np.arange(n), h.class_index] = 1.0
    vel = np.nan_to_num(kg.velocity_mps)
    has_vel = ~np.isnan(kg.velocity_mps[:, 0])
    max_conf = np.array([ev.confidence[list(m)].max() for m in h.support]) if n else np.empty(0)
    path_d = np.where(np.isfinite(kg.path_distance_m[:, a]), kg.path_distance_m[:, a], _NO_PATH_M)
    tl = kg.temporal
    track_v = np.nan_to_num(tl.track_velocity_mps)
    cols = [
        h.xy[:, 0],
        h.xy[:, 1],
        np.linalg.norm(h.xy, axis=1),
        h.size_m[:, 0],
        h.size_m[:, 1],
        np.cos(h.yaw_rad),
        np.sin(h.yaw_rad),
        *onehot.T,
        vel[:, 0],
        vel[:, 1],
        np.linalg.norm(vel, axis=1),
        has_vel,
        np.array([len(t) for t in kg.history_xy], dtype=float),
        tl.age_s,
        track_v[:, 0],
        track_v[:, 1],
        np.hypot(track_v[:, 0], track_v[:, 1]),
        np.cos(tl.heading_rad),
        np.sin(tl.heading_rad),
        tl.turn_rate_rad_s,
        np.array([len(m) for m in h.support], dtype=float),
        kg.supported_by.sum(axis=1),
        kg.status != Status.PARTNER_ONLY,
        kg.status == Status.PARTNER_ONLY,
        kg.cooperative,
        h.is_candidate,
        h.confidence,
        max_conf,
        kg.visibility[:, a] == Visibility.VISIBLE,
        kg.visibility[:, a] == Visibility.OCCLUDED,
        kg.visibility[:, a] == Visibility.UNCERTAIN,
        (kg.visibility == Visibility.VISIBLE).sum(axis=1),
        (kg.visibility == Visibility.OCCLUDED).sum(axis=1),
        kg.uncertainty,
        h.spread_m,
        kg.disagreement,
        kg.class_conflict,
        kg.free_space_conflict,
        kg.trust,
        kg.conflicts_ego_free_space,
        kg.distance_m[:, a],
        kg.longitudinal_m[:, a],
        kg.lateral_m[:, a],
        path_d,
        np.nan_to_num(kg.path_time_s[:, a], nan=-1.0),
        kg.near_trajectory[:, a],
        kg.path_relevant[:, a],
        np.maximum(0.0, 1.0 - path_d / cfg.relevance_radius_m),
        kg.coincides[:, a],
    ]
    values = (
        np.column_stack([np.asarray(c, dtype=np.float64) for c in cols])
        if n
        else np.empty((0, len(COLUMNS)))
    )
    return FeatureTable(columns=COLUMNS, values=values)


def compute_scene_action_features(kg: EnrichedKG, asker_id: str) -> FloatArray:
    """One (len(SCENE_ACTION),) row for the scene-action view (Q6/Q8) of ``asker_id``."""
    a = kg.agent_index(asker_id)
    agent = kg.agents[a]
    mask = ~kg.coincides[:, a]
    near = kg.near_trajectory[:, a] & mask
    ahead = mask & (kg.longitudinal_m[:, a] > 0) & (np.abs(kg.lateral_m[:, a]) < 2.0)
    speeds = np.linalg.norm(np.nan_to_num(kg.velocity_mps), axis=1)
    if ahead.any():
        k = np.flatnonzero(ahead)[np.argmin(kg.longitudinal_m[ahead, a])]
        min_ahead, ahead_speed = kg.longitudinal_m[k, a], speeds[k]
    else:
        min_ahead, ahead_speed = _NO_PATH_M, 0.0
    plan = agent.planned_trajectory
    start = np.array([agent.pose.x_m, agent.pose.y_m])
    if len(plan):
        steps = np.diff(np.vstack([start, plan]), axis=0)
        plan_len = float(np.linalg.norm(steps, axis=1).sum())
        heading = np.arctan2(steps[:, 1], steps[:, 0])
        turn = float(np.angle(np.exp(1j * (heading[-1] - heading[0])))) if len(steps) > 1 else 0.0
        c, s = np.cos(agent.pose.yaw_rad), np.sin(agent.pose.yaw_rad)
        d = plan[-1] - start
        lateral = float(-d[0] * s + d[1] * c)
    else:
        plan_len, turn, lateral = 0.0, 0.0, 0.0
    finite = kg.path_distance_m[mask, a]
    finite = finite[np.isfinite(finite)]
    return np.array(
        [
            float(mask.sum()),
            float(near.sum()),
            float((kg.path_relevant[:, a] & mask).sum()),
            float((near & (kg.visibility[:, a] != Visibility.VISIBLE)).sum()),
            float(finite.min()) if len(finite) else _NO_PATH_M,
            float(min_ahead),
            float(ahead_speed),
            float(np.hypot(*agent.velocity_mps)) if agent.velocity_mps else 0.0,
            plan_len,
            turn,
            lateral,
        ]
    )
