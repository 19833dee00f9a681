"""Stage 3b, trust: how far the ego's own view backs a hypothesis that only partners claim.

A partner may lie (``gmark_rdf.bench.attacks`` makes such partners). The ego cannot check what
it cannot see, but it can check claims inside space it observes as free. For a partner-only
hypothesis h that is not the ego's own body, lies inside the ego's sensor range and is not
occluded from the ego (vis(h, ego) = uncertain, ``kg.enrich``'s shadow test):

* clear_h = share of h's box outline (4 corners + centre) that no other box shadows from the
  ego, by the same corner-sector test (``kg.geometry.compute_shadowing``);
* p_d(h) = p_max(class) · 1 / (1 + exp((r − r50(class)) / w)) · (floor + (1 − floor) · clear_h),
  the ego's detection probability at range r — the detection model of
  ``perception.detection.PROFILES["realistic"]`` (V2V4Real's PointPillars), whose values
  :class:`TrustConfig` repeats (a test holds them equal: ``kg`` does not import ``perception``);
* the ego's silence has likelihood 1 − p_d if h is real and 1 if it is a ghost, so with a prior
  π that a partner's claim is honest, trust_h = π (1 − p_d) / (π (1 − p_d) + 1 − π);
* but an ego detection within the class gate (plus what h may have moved) of h's position in
  one of the last ``history_frames`` frames means the ego has seen the object: trust_h = 1.

h *conflicts with the ego's free space* (``gmark:conflictsWithEgoFreeSpace``) when trust_h <
``flag_below``. Every other hypothesis keeps trust 1: nothing the ego observed speaks against it.

Choices: the ego's misses in successive frames are *not* treated as independent looks (the real
kit's ego annotations miss the same objects frame after frame, V2V4Real's ego labelled about
half of the ground truth), so history only ever raises trust; a partner's confidence and track
are what an attacker controls, so they do not enter trust at all; the defaults (π = 0.85, flag
below 0.5, i.e. p_d > 0.82: a fully visible car within about 27.5 m, a truck or bus within about
34.5 m; a motorcycle, bicycle or pedestrian, whose top detection probability is at most 0.79,
is never flagged) are set so that
``gmark bench trust`` keeps false flags on honest partner-only hypotheses ≤ 5 % on the simulated
and the real dev benches (README, "Trust").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gmark_rdf.kg.associate import gate_array
from gmark_rdf.kg.config import DEFAULT_MAX_SPEED_MPS, AssociationConfig, TrustConfig
from gmark_rdf.kg.geometry import (
    OccluderSectors,
    compute_box_axes,
    compute_box_outline,
    compute_polar,
    compute_shadow_hits,
    sectors_from_polar,
)
from gmark_rdf.kg.model import BoolArray, Hypotheses, LocalEvidence
from gmark_rdf.scene.model import AGENT_BODY_SIZE_M, CLASSES, FloatArray

COINCIDE_M = 2.0  # a partner's box this close to the ego is the ego's own body

@dataclass(frozen=True, slots=True, kw_only=True)
class Trust:
    """Per hypothesis (H,): trust in [0, 1], the flag, and the ego's detection probability."""

    trust: FloatArray
    conflicts_ego_free_space: BoolArray
    ego_detection_probability: FloatArray  # p_d where tested, 0 elsewhere


_DEFAULT = TrustConfig()


def compute_trust(
    ev: LocalEvidence,
    hyps: Hypotheses,
    *,
    ego: int,
    free_space: BoolArray,
    distance_m: FloatArray,
    velocity_mps: FloatArray,
    assoc: AssociationConfig,
    cfg: TrustConfig | None = None,
    outline_polar: FloatArray | None = None,
    outline_sectors: OccluderSectors | None = None,
) -> Trust:
    """Trust of every hypothesis. ``free_space`` (H,): partner-only, inside the ego's range and
    not occluded from it (``kg.enrich``); ``distance_m`` (H,) from the ego; ``velocity_mps``
    (H, 2) the hypotheses' velocities (NaN unknown); ``outline_polar`` (2, 5, H + A), when given,
    the bearings and distances from the ego of the :func:`kg_boxes` outlines
    (``kg.geometry.compute_box_outline``), which ``kg.enrich`` has computed for visibility, and
    ``outline_sectors`` the ego's row of visibility's sectors from them (``(2, O)`` centre, ``(3,
    O)`` sector of ``kg.geometry.sectors_from_polar``), whose bearings, bounds and farthest
    corners the small-scene clear share reuses (lower bounds only where visibility had a
    blocker: the others are computed here)."""
    cfg = cfg or _DEFAULT
    n_h = len(hyps)
    trust = np.ones(n_h)
    p_d = np.zeros(n_h)
    tested = np.flatnonzero(free_space & (distance_m >= COINCIDE_M))
    if len(tested):
        if outline_polar is None:
            boxes = kg_boxes(ev, hyps)
            clear = compute_clear_share(boxes[len(hyps) + ego, 0:2], boxes, boxes[tested], tested)
        else:
            clear = clear_share_from_polar(
                outline_polar, outline_polar[:, :, tested], tested, outline_sectors
            )
        cls = [CLASSES[c] for c in hyps.class_index[tested]]
        pm = np.array([cfg.p_max[c] for c in cls])
        r50 = np.array([cfg.range50_m[c] for c in cls])
        falloff = 1.0 / (1.0 + np.exp((distance_m[tested] - r50) / cfg.falloff_width_m))
        p = pm * falloff * (cfg.occluded_floor + (1.0 - cfg.occluded_floor) * clear)
        silent = cfg.prior_honest * (1.0 - p)
        t = silent / (silent + 1.0 - cfg.prior_honest)
        seen = _seen_by_ego_before(ev, hyps, tested, velocity_mps, assoc, cfg.history_frames)
        trust[tested] = np.where(seen, 1.0, t)
        p_d[tested] = p
    return Trust(
        trust=trust, conflicts_ego_free_space=trust < cfg.flag_below, ego_detection_probability=p_d
    )


def kg_boxes(ev: LocalEvidence, hyps: Hypotheses) -> FloatArray:
    """(H + A, 5) boxes x, y, length, width, yaw: the hypotheses, then the agents' bodies."""
    agents = ev.agents
    out = np.empty((len(hyps) + len(agents), 5))
    out[: len(hyps), 0:2] = hyps.xy
    out[: len(hyps), 2:4] = hyps.size_m
    out[: len(hyps), 4] = hyps.yaw_rad
    out[len(hyps) :] = [
        (a.pose.x_m, a.pose.y_m, *AGENT_BODY_SIZE_M, a.pose.yaw_rad) for a in agents
    ]
    return out


def compute_outline_polar(viewpoint: FloatArray, boxes: FloatArray) -> FloatArray:
    """(2, 5, N) bearing and distance from ``viewpoint`` (2,) of the outline points (4 corners,
    centre: ``kg.geometry.compute_box_outline``) of (N, 5) boxes x, y, length, width, yaw."""
    axes = compute_box_axes(boxes[:, 4])
    outline = compute_box_outline(boxes[:, 0:2], boxes[:, 2] / 2, boxes[:, 3] / 2, axes)
    return compute_polar(viewpoint[None], outline.reshape(2, -1)).reshape(2, 5, len(boxes))


def compute_clear_share(
    viewpoint: FloatArray, boxes: FloatArray, targets: FloatArray, skip: np.ndarray
) -> FloatArray:
    """(T,) share of each target box's outline points (4 corners + centre) that no box of
    ``boxes`` shadows from ``viewpoint`` (2,) — the corner-sector test of ``kg.enrich``. Boxes and
    targets are (·, 5) rows x, y, length, width, yaw; ``skip`` (T,) is each target's own row in
    ``boxes`` (-1: none), which does not shadow it. Boxes within 2 m of the viewpoint (its own
    body, what coincides with it) cast no shadow."""
    polar = compute_outline_polar(viewpoint, np.concatenate((boxes, targets)))
    return clear_share_from_polar(polar[:, :, : len(boxes)], polar[:, :, len(boxes) :], skip)


# Up to this many (target point, box) tests the clear share is counted on Python floats (the
# polar coordinates come from numpy: ``math.hypot`` is not ``np.hypot`` bit for bit); above it,
# on arrays. Both evaluate the same expressions (tests hold them equal).
LOOP_CLEAR_TESTS = 1024


def clear_share_from_polar(
    box_polar: FloatArray,
    target_polar: FloatArray,
    skip: np.ndarray,
    box_sectors: OccluderSectors | None = None,
) -> FloatArray:
    """:func:`compute_clear_share` from the outlines' polar coordinates, (2, 5, O) of the boxes
    and (2, 5, T) of the targets (:func:`compute_outline_polar`); ``box_sectors``: see
    :func:`compute_trust` (``outline_sectors``)."""
    n_box, n_target = box_polar.shape[2], target_polar.shape[2]
    if 5 * n_target * n_box <= LOOP_CLEAR_TESTS:
        return _clear_share_loop(box_polar, target_polar, skip.tolist(), box_sectors)
    open_ = box_polar[1, 4] >= COINCIDE_M  # the centres' distances
    sectors = sectors_from_polar(box_polar[:, None], open_[None])
    hit = compute_shadow_hits(sectors.take(0), target_polar.transpose(0, 2, 1))  # (T, 5, O)
    own = np.flatnonzero(skip >= 0)
    hit[own, :, skip[own]] = False
    out: FloatArray = 1.0 - hit.any(axis=2).mean(axis=1)
    return out


def _clear_share_loop(
    box_polar: FloatArray,
    target_polar: FloatArray,
    skip: list[int],
    box_sectors: OccluderSectors | None = None,
) -> FloatArray:
    """:func:`clear_share_from_polar` on Python floats: the same hit test and count."""
    t_angle, t_dist = target_polar.tolist()
    pi, two_pi = math.pi, 2.0 * math.pi
    if box_sectors is None:
        sectors = _box_sectors_loop(box_polar)
    else:
        sectors = _reused_sectors(box_polar, box_sectors)
    out = np.empty(len(skip))
    for j, own in enumerate(skip):
        blocked = 0
        for r in range(5):
            tb, td = t_angle[r][j], t_dist[r][j]
            for o, centre, lo, hi, far in sectors:
                if o != own and td > far and lo <= (tb - centre + pi) % two_pi - pi <= hi:
                    blocked += 1
                    break
        out[j] = 1.0 - blocked / 5
    return out


def _box_sectors_loop(box_polar: FloatArray) -> list[tuple[int, float, float, float, float]]:
    """(box, centre bearing, lo, hi, farthest corner) of the boxes that may shadow: those whose
    centre lies 2 m or more from the viewpoint (``sectors_from_polar``'s expressions)."""
    angle, dist = box_polar.tolist()
    pi, two_pi = math.pi, 2.0 * math.pi
    sectors = []
    for o, (centre, centre_d) in enumerate(zip(angle[4], dist[4], strict=True)):
        if centre_d >= COINCIDE_M:
            delta = [(angle[r][o] - centre + pi) % two_pi - pi for r in range(4)]
            far = max(dist[0][o], dist[1][o], dist[2][o], dist[3][o])
            sectors.append((o, centre, min(delta), max(delta), far))
    return sectors


def _reused_sectors(
    box_polar: FloatArray, box_sectors: OccluderSectors
) -> list[tuple[int, float, float, float, float]]:
    """:func:`_box_sectors_loop` from visibility's sectors of the same outlines: the bearing,
    upper bound and farthest corner of every box, the lower bound where visibility had a
    blocker (elsewhere it is inf and computed here, as ``_box_sectors_loop`` does)."""
    pi, two_pi = math.pi, 2.0 * math.pi
    bearings, centre_d = box_sectors.centre.tolist()
    lows, highs, fars = box_sectors.sector.tolist()
    sectors = []
    for o, d in enumerate(centre_d):
        if d >= COINCIDE_M:
            lo = lows[o]
            if lo == math.inf:  # not a blocker of visibility's (it holds the viewpoint)
                corners = box_polar[0, 0:4, o].tolist()
                lo = min((a - bearings[o] + pi) % two_pi - pi for a in corners)
            sectors.append((o, bearings[o], lo, highs[o], fars[o]))
    return sectors


def _seen_by_ego_before(
    ev: LocalEvidence,
    hyps: Hypotheses,
    tested: np.ndarray,
    velocity_mps: FloatArray,
    assoc: AssociationConfig,
    n_frames: int,
) -> BoolArray:
    """(T,) the ego detected something within the gate of h's earlier position (h moved back at
    its velocity; without one, up to s_max of its class allowed) in one of the last frames."""
    scene = ev.scene
    seen = np.zeros(len(tested), dtype=bool)
    frames = scene.history[-n_frames:] if n_frames else ()
    if not frames:
        return seen
    gates = gate_array(assoc)[hyps.class_index[tested]]
    s_max = np.array([DEFAULT_MAX_SPEED_MPS[CLASSES[c]] for c in hyps.class_index[tested]])
    v = velocity_mps[tested]
    known = ~np.isnan(v[:, 0])
    for frame in frames:
        ego = next(a for a in frame.agents if a.role == "ego")
        if not ego.observations:
            continue
        dt = scene.timestamp_s - frame.timestamp_s
        past = hyps.xy[tested] - np.where(known[:, None], v, 0.0) * dt
        allowance = gates + np.where(known, 0.0, s_max * dt)
        xy = np.array([(o.x_m, o.y_m) for o in ego.observations])
        d = np.hypot(*(xy[None] - past[:, None]).transpose(2, 0, 1)).min(axis=1)
        seen |= d < allowance
    return seen
