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
* trust_h and conflicts-with-ego-free-space: how strongly the ego's silence speaks against such
  a claim, from the ego's detection probability there (``kg.trust``).
* r_h = max(0, 1 − d_path/radius), d_path = distance to the ego's planned path, the polyline
  from the ego's position through its waypoints (segments, not only waypoints).
* Relations per agent a, in a's own frame: front-of |θ| ≤ θ_f, behind |θ| ≥ 180° − θ_f,
  right-of (y > 0) / left-of otherwise; near: d < near_m;
  near-trajectory: d_path < near_trajectory_m;
  path-relevant: d_path < path_relevant_m; coincides: d < 2 m (the hypothesis *is* a's body).
"""

from __future__ import annotations

import numpy as np

from gmark_rdf.kg.associate import gate_array
from gmark_rdf.kg.config import AssociationConfig, EnrichmentConfig
from gmark_rdf.kg.geometry import (
    OccluderSectors,
    compute_box_axes,
    compute_box_outline,
    compute_frame_offsets,
    compute_points_outside_boxes,
    compute_polar,
    compute_shadow_hits,
    compute_vertices_distance,
    sectors_from_polar,
)
from gmark_rdf.kg.model import (
    BoolArray,
    EnrichedKG,
    Hypotheses,
    IntArray,
    LocalEvidence,
    Sector,
    Status,
    TemporalLinks,
    Visibility,
)
from gmark_rdf.kg.temporal import link_history
from gmark_rdf.kg.trust import compute_trust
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


def _filled(shape: tuple[int, ...], value: float, dtype: type = np.float64) -> np.ndarray:
    """``np.full`` without its Python-level wrapper (it shows on arrays of tens of elements)."""
    out: np.ndarray = np.empty(shape, dtype=dtype)
    out.fill(value)
    return out


_DEFAULT_ENRICHMENT = EnrichmentConfig()
_DEFAULT_ASSOCIATION = AssociationConfig()
_BODY_SIZE_M = np.array(AGENT_BODY_SIZE_M)[:, None]  # (2, 1) length, width


def enrich(
    ev: LocalEvidence,
    hyps: Hypotheses,
    cfg: EnrichmentConfig | None = None,
    assoc: AssociationConfig | None = None,
    temporal: TemporalLinks | None = None,
) -> EnrichedKG:
    """``temporal``: the links of ``hyps`` into the scene's history (``kg.temporal``), made here
    when not given."""
    cfg = cfg or _DEFAULT_ENRICHMENT
    assoc = assoc or _DEFAULT_ASSOCIATION
    temporal = temporal or link_history(ev.scene, hyps, ev, assoc=assoc)
    agents = ev.agents
    n_h, n_a = len(hyps), len(agents)
    supported = np.zeros((n_h, n_a), dtype=bool)
    supported[hyps.cluster_of, ev.agent_index] = True
    ego = next(i for i, a in enumerate(agents) if a.role == "ego")
    cooperative = np.add.reduce(supported, axis=1) >= 2
    ego_supported = supported[:, ego]
    status = np.where(ego_supported, np.where(cooperative, _COOPERATIVE, _EGO_ONLY), _PARTNER_ONLY)

    # (4, A): x, y, yaw, sensor range of each agent
    agent_t = np.array(
        [(a.pose.x_m, a.pose.y_m, a.pose.yaw_rad, a.sensor_range_m) for a in agents]
    ).reshape(n_a, 4).T
    agent_axes = compute_box_axes(agent_t[2])
    offsets = hyps.xy.T[:, :, None] - agent_t[0:2, None, :]  # (2, H, A)
    distance = np.hypot(offsets[0], offsets[1])
    lat, lon = compute_frame_offsets(offsets, agent_axes)
    abs_theta = np.abs(np.degrees(np.arctan2(lat, lon)))
    front = cfg.front_half_angle_deg
    sector = np.where(
        abs_theta <= front,
        _FRONT,
        np.where(abs_theta >= 180.0 - front, _BEHIND, np.where(lat > 0, _RIGHT, _LEFT)),
    )

    visibility, occluder, polar, sectors = _visibility(hyps, supported, agent_t, distance)
    path_d, path_t = _paths(ev, hyps, agent_t)

    eps = gate_array(assoc)[hyps.class_index]
    geo = np.minimum(1.0, hyps.spread_m / eps)
    class_conflict = _class_conflict(ev, hyps, eps, supported)
    free_space = (
        ~ego_supported
        & (visibility[:, ego] == _UNCERTAIN)
        & (distance[:, ego] <= agents[ego].sensor_range_m)
    )
    disagreement = 1.0 - (1.0 - geo) * (1.0 - class_conflict) * (
        1.0 - FREE_SPACE_WEIGHT * free_space
    )
    uncertainty = 1.0 - hyps.confidence * (1.0 - geo) * (
        1.0 - cfg.candidate_uncertainty * hyps.is_candidate
    )
    velocity = _velocity(ev, hyps, temporal)
    trust = compute_trust(
        ev,
        hyps,
        ego=ego,
        free_space=free_space,
        distance_m=distance[:, ego],
        velocity_mps=velocity,
        assoc=assoc,
        cfg=cfg.trust,
        outline_polar=None if polar is None else polar[:, ego],
        outline_sectors=None if sectors is None else sectors.take(ego),
    )
    relevance = np.maximum(0.0, 1.0 - path_d[:, ego] / cfg.relevance_radius_m)

    return EnrichedKG(
        association=assoc,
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
        trust=trust.trust,
        conflicts_ego_free_space=trust.conflicts_ego_free_space,
        cooperative=cooperative,
        low_conflict=disagreement < cfg.low_conflict_max,
        velocity_mps=velocity,
        history_xy=temporal.track_xy,
        temporal=temporal,
    )


def _paths(
    ev: LocalEvidence, hyps: Hypotheses, agent_t: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """(H, A) distance to each agent's planned path (inf without one) and time along it (NaN)."""
    n_h, n_a = len(hyps), len(ev.agents)
    plans = [(i, a.planned_trajectory) for i, a in enumerate(ev.agents)]
    plans = [(i, plan) for i, plan in plans if len(plan)]
    if plans and n_h:
        # each path is the polyline from the agent's position through its waypoints
        n_seg = [len(p) for _, p in plans]
        vertices = np.zeros((2, len(plans), max(n_seg) + 1))
        for k, (i, plan) in enumerate(plans):
            vertices[:, k, 0] = agent_t[0:2, i]
            vertices[:, k, 1 : len(plan) + 1] = plan.T
        d, along = compute_vertices_distance(hyps.xy, vertices, n_seg)
        t = along * np.array([ev.agents[i].trajectory_dt_s for i, _ in plans])
        if len(plans) == n_a:  # every agent has a plan (the usual case)
            return d, t
    path_d = _filled((n_h, n_a), np.inf)
    path_t = _filled((n_h, n_a), np.nan)
    if plans and n_h:
        planners = [i for i, _ in plans]
        path_d[:, planners] = d
        path_t[:, planners] = t
    return path_d, path_t


def _visibility(
    hyps: Hypotheses, supported: BoolArray, agent_t: FloatArray, distance: FloatArray
) -> tuple[IntArray, IntArray, FloatArray | None, OccluderSectors | None]:
    """vis(h, a) codes, the nearest occluder (hypothesis index, or -2-k for agent k's body),
    the (2, A, 5, H + A) polar coordinates of the boxes' outlines seen from each agent and
    their sectors (both None when nothing is tested), which trust reuses.

    ``agent_t`` (4, A) holds each agent's x, y, yaw and sensor range. Only the (h, a) pairs an
    agent did not observe but could have (inside its sensor range) are tested for shadows.
    """
    n_h, n_a = supported.shape
    visibility = np.where(supported, _VISIBLE, _UNCERTAIN)
    occluder = _filled((n_h, n_a), -1, np.int64)
    tested = ~supported & (distance <= agent_t[3])
    ta, th = tested.T.nonzero()  # tested (agent, hypothesis) pairs
    if len(ta) == 0:
        return visibility, occluder, None, None
    pos = agent_t[0:2].T
    # the boxes: hypotheses, then the agents' own bodies; rows x, y, half length, half width, yaw
    boxes = np.empty((5, n_h + n_a))
    boxes[0:2, :n_h] = hyps.xy.T
    boxes[2:4, :n_h] = hyps.size_m.T
    boxes[4, :n_h] = hyps.yaw_rad
    boxes[0:2, n_h:] = agent_t[0:2]
    boxes[4, n_h:] = agent_t[2]
    boxes[2:4, n_h:] = _BODY_SIZE_M
    boxes[2:4] /= 2.0
    centres, half_length, half_width = boxes[0:2].T, boxes[2], boxes[3]
    axes = compute_box_axes(boxes[4])
    outline = compute_box_outline(centres, half_length, half_width, axes)
    # boxes holding the viewpoint cast no shadow (an agent's own body, centred on it, among
    # them), nor do the hypotheses that coincide with the agent
    if n_a * (n_h + n_a) <= LOOP_SHADOW_TESTS:
        blockers = _blockers_loop(boxes, axes, agent_t, distance)
    else:
        blockers = compute_points_outside_boxes(pos, centres, half_length, half_width, axes, 0.5)
        blockers[:, :n_h] &= (distance >= COINCIDE_M).T
    polar = compute_polar(pos, outline.reshape(2, -1)).reshape(2, n_a, *outline.shape[1:])
    sectors = sectors_from_polar(polar, blockers)
    if len(ta) * (n_h + n_a) <= LOOP_SHADOW_TESTS:
        h, a, o = _nearest_shadows_loop(sectors, ta, th)
    else:
        h, a, o = _nearest_shadows_array(sectors, ta, th)
    visibility[h, a] = _OCCLUDED
    occluder[h, a] = np.where(o < n_h, o, n_h - 2 - o)  # box n_h + j is agent j's body: -2-j
    return visibility, occluder, polar, sectors


def _blockers_loop(
    boxes: FloatArray, axes: FloatArray, agent_t: FloatArray, distance: FloatArray
) -> BoolArray:
    """(A, O) which boxes may shadow for each agent, on Python floats: the box does not hold the
    agent's position (``kg.geometry.compute_points_outside_boxes``, 0.5 m margin, the same
    expressions) and, for a hypothesis, does not coincide with the agent."""
    x, y, half_length, half_width, _ = boxes.tolist()
    ms, c, sn = axes.tolist()
    n_h = len(distance)
    far = (distance >= COINCIDE_M).T.tolist()
    out = []
    for a, (px, py) in enumerate(zip(agent_t[0].tolist(), agent_t[1].tolist(), strict=True)):
        row = []
        for o, (bx, by) in enumerate(zip(x, y, strict=True)):
            dx, dy = px - bx, py - by
            lat, lon = dx * ms[o] + dy * c[o], dx * c[o] + dy * sn[o]
            row.append(
                (abs(lat) > half_width[o] + 0.5 or abs(lon) > half_length[o] + 0.5)
                and (o >= n_h or far[a][o])
            )
        out.append(row)
    return np.array(out, dtype=bool).reshape(len(out), len(x))


# Up to this many (tested pair, box) tests, the shadow test runs as a loop over Python lists:
# numpy's per-call overhead, not arithmetic, is what those few hundred comparisons cost. Above
# it, on (K, O) arrays. Both evaluate the same expressions in the same order (tests hold them
# equal on random scenes).
LOOP_SHADOW_TESTS = 1024


def _nearest_shadows_array(
    sectors: OccluderSectors, ta: IntArray, th: IntArray
) -> tuple[IntArray, IntArray, IntArray]:
    """(hypothesis, agent, box) of each tested pair that a box shadows, with its nearest such
    box (the first on equal distances); a box never shadows itself."""
    rows = sectors.take(ta)  # (k, K, O): the tested pairs' viewpoints
    hit = compute_shadow_hits(rows, sectors.centre[:, ta, th])
    shadow = np.where(hit, rows.centre[1], np.inf)
    k = np.arange(len(ta))
    shadow[k, th] = np.inf  # no box shadows itself
    best = shadow.argmin(axis=1)
    found = shadow[k, best] < np.inf
    return th[found], ta[found], best[found]


def _nearest_shadows_loop(
    sectors: OccluderSectors, ta: IntArray, th: IntArray
) -> tuple[IntArray, IntArray, IntArray]:
    """:func:`_nearest_shadows_array` as a loop: the same hit test (the target farther than the
    box's farthest corner, its wrapped bearing offset inside the box's corner sector)."""
    bearing, centre_d = sectors.centre.tolist()
    lo, hi, far = sectors.sector.tolist()
    pi, two_pi = np.pi, 2.0 * np.pi
    found: list[tuple[int, int, int]] = []
    for a, h in zip(ta.tolist(), th.tolist(), strict=True):
        b_a, d_a, lo_a, hi_a = bearing[a], centre_d[a], lo[a], hi[a]
        tb, td = b_a[h], d_a[h]
        best, best_o = np.inf, -1
        for o, f in enumerate(far[a]):
            if td > f and o != h:
                dt = (tb - b_a[o] + pi) % two_pi - pi
                if lo_a[o] <= dt <= hi_a[o] and d_a[o] < best:
                    best, best_o = d_a[o], o
        if best_o >= 0:
            found.append((h, a, best_o))
    out = np.array(found, dtype=np.int64).reshape(len(found), 3).T
    return out[0], out[1], out[2]


# Below this many (hypothesis, observation) pairs, class conflict compares all pairs directly;
# above it a k-d tree finds the nearby ones (same result, n log n).
BRUTE_FORCE_PAIRS = 4096


def _class_conflict(
    ev: LocalEvidence, hyps: Hypotheses, eps: FloatArray, supported: BoolArray
) -> FloatArray:
    """n_other / (n_other + |S(h)|): other-class claims of agents outside S(h) within ε of h."""
    n_h = len(hyps)
    if n_h == 0 or (ev.class_index == ev.class_index[0]).all():
        return np.zeros(n_h)  # one class in the scene: nothing can conflict
    if n_h * len(ev.observations) <= BRUTE_FORCE_PAIRS:
        n_other = _count_other_class_brute(ev, hyps, eps, supported)
    else:
        n_other = _count_other_class_tree(ev, hyps, eps, supported)
    n_support = np.bincount(hyps.cluster_of, minlength=n_h)
    out: FloatArray = n_other / (n_other + n_support)
    return out


def _count_other_class_brute(
    ev: LocalEvidence, hyps: Hypotheses, eps: FloatArray, supported: BoolArray
) -> FloatArray:
    """Other-class claims near each hypothesis, from the full (H, N) distance matrix."""
    d = np.hypot(ev.xy[:, 0] - hyps.xy[:, 0:1], ev.xy[:, 1] - hyps.xy[:, 1:2])  # (H, N)
    other = (
        (ev.class_index != hyps.class_index[:, None])
        & ~supported.take(ev.agent_index, axis=1)
        & (d < eps[:, None])
    )
    n_other: FloatArray = np.add.reduce(other, axis=1, dtype=np.float64)
    return n_other


def _count_other_class_tree(
    ev: LocalEvidence, hyps: Hypotheses, eps: FloatArray, supported: BoolArray
) -> FloatArray:
    """Other-class claims near each hypothesis, candidates from a k-d tree ball query."""
    from scipy.spatial import cKDTree  # ~0.5 s to import: only for scenes that need the tree

    n_h = len(hyps)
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
    n_other: FloatArray = np.bincount(owner[other], minlength=n_h).astype(np.float64)
    return n_other


def _velocity(ev: LocalEvidence, hyps: Hypotheses, temporal: TemporalLinks) -> FloatArray:
    """Velocity per hypothesis: the confidence-weighted mean of its support's reported
    velocities, else its temporal chain's (NaN when neither exists)."""
    n_h = len(hyps)
    reported = ~np.isnan(ev.velocity_mps[:, 0])
    velocity = temporal.track_velocity_mps.copy()
    if reported.any():
        w = np.where(reported, np.maximum(ev.confidence, 1e-6), 0.0)
        den = np.bincount(hyps.cluster_of, weights=w, minlength=n_h).astype(np.float64, copy=False)
        some = den > 0
        wv = w[:, None] * np.where(reported[:, None], ev.velocity_mps, 0.0)
        for axis in (0, 1):
            num = np.bincount(hyps.cluster_of, weights=wv[:, axis], minlength=n_h)
            np.divide(num, den, out=velocity[:, axis], where=some)
    return velocity
