"""Stage 3, enrichment: provenance, per-agent visibility, uncertainty, disagreement, relations.

Definitions (all distances in metres, in the ego frame):

* vis(h, a): ``visible`` if a observed h; ``occluded`` if h is inside a's sensor range, a did
  not observe it, and a nearer box (another hypothesis or another CAV's body) shadows it along
  the line of sight (its bearing inside the box's corner sector and farther than the box's
  farthest corner); ``uncertain`` otherwise. Boxes that contain a's position are no occluders.
* u_h = 1 − (1 − (1 − c_h)) (1 − min(1, spread/ε)) (1 − κ·[candidate]), κ = candidate_uncertainty.
* γ_h = 1 − (1 − min(1, spread/ε)) (1 − class_conflict) (1 − 0.5·[free-space conflict]) where
  class_conflict = n_other / (n_other + |S(h)|), n_other = observations of *another* class from
  agents outside S(h) within ε of h, and a free-space conflict is a claim not supported by the
  ego that lies in the ego's range with a clear line of sight (the ego should have seen it).
* r_h = max(0, 1 − d_path/radius), d_path = distance to the ego's planned path, the polyline
  from the ego's position through its waypoints (segments, not only waypoints).
* Relations per agent a, in a's own frame: front-of |θ| ≤ θ_f, behind |θ| ≥ 180° − θ_f,
  right-of (y > 0) / left-of otherwise; near: d < near_m;
  near-trajectory: d_path < near_trajectory_m;
  path-relevant: d_path < path_relevant_m; coincides: d < 2 m (the hypothesis *is* a's body).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from gmark_rdf.kg.associate import gate_array
from gmark_rdf.kg.config import AssociationConfig, EnrichmentConfig
from gmark_rdf.kg.evidence import collect_track_history
from gmark_rdf.kg.geometry import (
    compute_box_corners,
    compute_points_in_boxes,
    compute_polyline_distance,
    compute_shadowing,
)
from gmark_rdf.kg.model import EnrichedKG, Hypotheses, LocalEvidence, Sector, Status, Visibility
from gmark_rdf.scene.model import AGENT_BODY_SIZE_M, FloatArray

COINCIDE_M = 2.0
# Plain ints of the enum codes: numpy's where/select on IntEnum members pays enum lookups.
_VISIBLE, _OCCLUDED, _UNCERTAIN = (
    int(Visibility.VISIBLE),
    int(Visibility.OCCLUDED),
    int(Visibility.UNCERTAIN),
)
_EGO_ONLY, _PARTNER_ONLY, _COOPERATIVE = (
    int(Status.EGO_ONLY),
    int(Status.PARTNER_ONLY),
    int(Status.COOPERATIVE),
)
_FRONT, _BEHIND, _LEFT, _RIGHT = (
    int(Sector.FRONT),
    int(Sector.BEHIND),
    int(Sector.LEFT),
    int(Sector.RIGHT),
)
FREE_SPACE_WEIGHT = 0.5
_HISTORY_FIT_POINTS = 5


def enrich(
    ev: LocalEvidence,
    hyps: Hypotheses,
    cfg: EnrichmentConfig | None = None,
    assoc: AssociationConfig | None = None,
) -> EnrichedKG:
    cfg = cfg or EnrichmentConfig()
    assoc = assoc or AssociationConfig()
    n_h, n_a = len(hyps), len(ev.agents)
    supported = np.zeros((n_h, n_a), dtype=bool)
    supported[hyps.cluster_of, ev.agent_index] = True
    ego = next(i for i, a in enumerate(ev.agents) if a.role == "ego")
    n_agents = supported.sum(axis=1)
    status = np.where(
        supported[:, ego],
        np.where(n_agents > 1, _COOPERATIVE, _EGO_ONLY),
        _PARTNER_ONLY,
    ).astype(np.int64)

    pos = np.array([(a.pose.x_m, a.pose.y_m) for a in ev.agents]).reshape(n_a, 2)
    yaw = np.array([a.pose.yaw_rad for a in ev.agents])
    rel = hyps.xy[:, None, :] - pos[None, :, :]  # (H, A, 2)
    distance = np.hypot(rel[..., 0], rel[..., 1])
    c, s = np.cos(yaw), np.sin(yaw)
    lon = rel[..., 0] * c + rel[..., 1] * s
    lat = -rel[..., 0] * s + rel[..., 1] * c
    abs_theta = np.abs(np.degrees(np.arctan2(lat, lon)))
    front = cfg.front_half_angle_deg
    sector = np.where(
        abs_theta <= front,
        _FRONT,
        np.where(abs_theta >= 180.0 - front, _BEHIND, np.where(lat > 0, _RIGHT, _LEFT)),
    ).astype(np.int64)

    visibility, occluder = _visibility(ev, hyps, supported, pos, yaw, distance)

    path_d = np.full((n_h, n_a), np.inf)
    path_t = np.full((n_h, n_a), np.nan)
    for i, agent in enumerate(ev.agents):
        if len(agent.planned_trajectory) and n_h:
            poly = np.vstack([pos[i], agent.planned_trajectory])
            d, along = compute_polyline_distance(hyps.xy, poly)
            path_d[:, i] = d
            path_t[:, i] = along * agent.trajectory_dt_s

    eps = gate_array(assoc)[hyps.class_index]
    geo = np.minimum(1.0, hyps.spread_m / eps)
    class_conflict = _class_conflict(ev, hyps, eps, supported)
    ego_range = ev.agents[ego].sensor_range_m
    free_space = (
        (~supported[:, ego]) & (visibility[:, ego] == _UNCERTAIN) & (distance[:, ego] <= ego_range)
    )
    disagreement = 1.0 - (1.0 - geo) * (1.0 - class_conflict) * (
        1.0 - FREE_SPACE_WEIGHT * free_space
    )
    uncertainty = 1.0 - hyps.confidence * (1.0 - geo) * (
        1.0 - cfg.candidate_uncertainty * hyps.is_candidate
    )
    velocity, history = _motion(ev, hyps)
    relevance = np.maximum(0.0, 1.0 - path_d[:, ego] / cfg.relevance_radius_m)

    return EnrichedKG(
        evidence=ev,
        hypotheses=hyps,
        supported_by=supported,
        status=status,
        visibility=visibility,
        occluder=occluder,
        distance_m=distance,
        longitudinal_m=lon,
        lateral_m=lat,
        sector=sector,
        near=distance < cfg.near_m,
        coincides=distance < COINCIDE_M,
        path_distance_m=path_d,
        path_time_s=path_t,
        near_trajectory=path_d < cfg.near_trajectory_m,
        path_relevant=path_d < cfg.path_relevant_m,
        relevance=relevance,
        uncertainty=uncertainty,
        disagreement=disagreement,
        class_conflict=class_conflict,
        free_space_conflict=free_space,
        cooperative=n_agents >= 2,
        low_conflict=disagreement < cfg.low_conflict_max,
        velocity_mps=velocity,
        history_xy=history,
    )


def _visibility(
    ev: LocalEvidence,
    hyps: Hypotheses,
    supported: np.ndarray,
    pos: FloatArray,
    yaw: FloatArray,
    distance: FloatArray,
) -> tuple[np.ndarray, np.ndarray]:
    """vis(h, a) codes and the nearest occluder (hypothesis index, or -2-k for agent k's body)."""
    n_h, n_a = supported.shape
    visibility = np.where(supported, _VISIBLE, _UNCERTAIN).astype(np.int64)
    occluder = np.full((n_h, n_a), -1, dtype=np.int64)
    if n_h == 0:
        return visibility, occluder
    body_l = np.full(n_a, AGENT_BODY_SIZE_M[0])
    body_w = np.full(n_a, AGENT_BODY_SIZE_M[1])
    centres = np.vstack([hyps.xy, pos])
    length = np.concatenate([hyps.size_m[:, 0], body_l])
    width = np.concatenate([hyps.size_m[:, 1], body_w])
    heading = np.concatenate([hyps.yaw_rad, yaw])
    corners = compute_box_corners(centres, length, width, heading)
    contains = compute_points_in_boxes(pos, centres, length, width, heading, margin_m=0.5)  # (A, O)
    labels = np.concatenate([np.arange(n_h), -2 - np.arange(n_a)])
    ranges = np.array([agent.sensor_range_m for agent in ev.agents])
    # (H, A): hypotheses an agent did not observe but could have (inside its sensor range)
    tested = ~supported & (distance <= ranges[None, :])
    if not tested.any():
        return visibility, occluder
    blockers = ~contains  # (A, O): boxes holding the viewpoint cast no shadow
    blockers[np.arange(n_a), n_h + np.arange(n_a)] = False  # nor does an agent's own body
    blockers[:, :n_h] &= (distance >= COINCIDE_M).T
    shadow = compute_shadowing(pos, corners, centres, hyps.xy, blockers)  # (A, H, O)
    shadow[:, np.arange(n_h), np.arange(n_h)] = np.inf  # no box shadows itself
    best = np.argmin(shadow, axis=2)  # (A, H)
    hidden = np.isfinite(shadow.min(axis=2)).T & tested
    visibility[hidden] = _OCCLUDED
    occluder[hidden] = labels[best.T[hidden]]
    return visibility, occluder


def _class_conflict(
    ev: LocalEvidence, hyps: Hypotheses, eps: FloatArray, supported: np.ndarray
) -> FloatArray:
    """n_other / (n_other + |S(h)|): other-class claims of agents outside S(h) within ε of h."""
    n_h = len(hyps)
    if n_h == 0 or (ev.class_index == ev.class_index[0]).all():
        return np.zeros(n_h)  # one class in the scene: nothing can conflict
    found = cKDTree(ev.xy).query_ball_point(hyps.xy, r=eps)
    lens = np.fromiter((len(f) for f in found), np.int64, n_h)
    flat = np.fromiter((m for f in found for m in f), np.int64, int(lens.sum()))
    owner = np.repeat(np.arange(n_h), lens)
    d = np.hypot(*(ev.xy[flat] - hyps.xy[owner]).T)
    other = (
        (ev.class_index[flat] != hyps.class_index[owner])
        & ~supported[owner, ev.agent_index[flat]]
        & (d < eps[owner])
    )
    n_other = np.bincount(owner[other], minlength=n_h).astype(np.float64)
    n_support = np.bincount(hyps.cluster_of, minlength=n_h).astype(np.float64)
    out: FloatArray = n_other / (n_other + n_support)
    return out


def _motion(ev: LocalEvidence, hyps: Hypotheses) -> tuple[FloatArray, tuple[FloatArray, ...]]:
    """Velocity per hypothesis (reported, else fitted on its track history) and the track."""
    n_h = len(hyps)
    reported = ~np.isnan(ev.velocity_mps[:, 0])
    velocity = np.full((n_h, 2), np.nan)
    den = np.zeros(n_h)
    if reported.any():  # confidence-weighted mean of the reported velocities of the support
        w = np.where(reported, np.maximum(ev.confidence, 1e-6), 0.0)
        den = np.bincount(hyps.cluster_of, weights=w, minlength=n_h).astype(np.float64)
        some = den > 0
        for axis in (0, 1):
            v = np.where(reported, ev.velocity_mps[:, axis], 0.0)
            num = np.bincount(hyps.cluster_of, weights=w * v, minlength=n_h)
            velocity[some, axis] = num[some] / den[some]
    empty = np.empty((0, 3))
    scene = ev.scene
    if not scene.history:
        return velocity, (empty,) * n_h
    tracks = collect_track_history(scene)
    history: list[FloatArray] = []
    t_now = scene.timestamp_s
    for k, members in enumerate(hyps.support):
        track = empty
        for m in sorted(members, key=lambda m: -ev.confidence[m]):
            o = ev.observations[m]
            if o.track_id is not None and (o.agent_id, o.track_id) in tracks:
                track = np.array(tracks[(o.agent_id, o.track_id)])
                break
        history.append(track)
        if den[k] == 0 and len(track):
            pts = np.vstack([track[-_HISTORY_FIT_POINTS:], [[t_now, *hyps.xy[k]]]])
            t = pts[:, 0] - t_now
            if np.ptp(t) > 0:
                velocity[k] = np.polyfit(t, pts[:, 1:], 1)[0]
    return velocity, tuple(history)
