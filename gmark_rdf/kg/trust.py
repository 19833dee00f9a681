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

from dataclasses import dataclass

import numpy as np

from gmark_rdf.kg.associate import gate_array
from gmark_rdf.kg.config import DEFAULT_MAX_SPEED_MPS, AssociationConfig, TrustConfig
from gmark_rdf.kg.geometry import compute_box_axes, compute_box_outline, compute_shadowing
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
) -> Trust:
    """Trust of every hypothesis. ``free_space`` (H,): partner-only, inside the ego's range and
    not occluded from it (``kg.enrich``); ``distance_m`` (H,) from the ego; ``velocity_mps``
    (H, 2) the hypotheses' velocities (NaN unknown)."""
    cfg = cfg or _DEFAULT
    n_h = len(hyps)
    trust = np.ones(n_h)
    p_d = np.zeros(n_h)
    tested = np.flatnonzero(free_space & (distance_m >= COINCIDE_M))
    if len(tested):
        clear = _clear_share(ev, hyps, ego, tested)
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


def compute_clear_share(
    viewpoint: FloatArray, boxes: FloatArray, targets: FloatArray, skip: np.ndarray
) -> FloatArray:
    """(T,) share of each target box's outline points (4 corners + centre) that no box of
    ``boxes`` shadows from ``viewpoint`` (2,) — the corner-sector test of ``kg.enrich``. Boxes and
    targets are (·, 5) rows x, y, length, width, yaw; ``skip`` (T,) is each target's own row in
    ``boxes`` (-1: none), which does not shadow it. Boxes within 2 m of the viewpoint (its own
    body, what coincides with it) cast no shadow."""
    def outline(b: FloatArray) -> FloatArray:
        axes = compute_box_axes(b[:, 4])
        return compute_box_outline(b[:, 0:2], b[:, 2] / 2, b[:, 3] / 2, axes)  # (2, 5, n)

    corners = outline(boxes)[:, :4].transpose(2, 1, 0)  # (O, 4, 2)
    target_points = outline(targets)
    open_ = np.hypot(*(boxes[:, 0:2] - viewpoint).T) >= COINCIDE_M
    out = np.empty(len(targets))
    for j in range(len(targets)):
        blockers = open_.copy()
        if skip[j] >= 0:
            blockers[skip[j]] = False
        hit = compute_shadowing(
            viewpoint[None], corners, boxes[:, 0:2], target_points[:, :, j].T, blockers[None]
        )
        out[j] = 1.0 - np.isfinite(hit[0]).any(axis=1).mean()
    return out


def _clear_share(ev: LocalEvidence, hyps: Hypotheses, ego: int, tested: np.ndarray) -> FloatArray:
    """(T,) :func:`compute_clear_share` of the tested hypotheses from the ego, among all boxes."""
    boxes = kg_boxes(ev, hyps)
    return compute_clear_share(boxes[len(hyps) + ego, 0:2], boxes, boxes[tested], tested)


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
    if n_frames == 0:
        return seen
    gates = gate_array(assoc)[hyps.class_index[tested]]
    s_max = np.array([DEFAULT_MAX_SPEED_MPS[CLASSES[c]] for c in hyps.class_index[tested]])
    v = velocity_mps[tested]
    known = ~np.isnan(v[:, 0])
    for frame in scene.history[-n_frames:]:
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
