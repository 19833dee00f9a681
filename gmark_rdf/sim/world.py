"""Seeded BEV traffic simulation at 10 Hz: IDM car following, lane changes, signals, recycling.

``simulate_scene`` returns the ground-truth world state of every frame; spawning lives in
``spawn``, sensing and detection are separate stages (``sensor``, ``detection``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gmark_rdf.sim.agents import CLASS_INDEX, CLASSES, IDM_BY_CLASS, compute_idm_accel, sample_size
from gmark_rdf.sim.geometry import FloatArray
from gmark_rdf.sim.roads import Path, Road, build_road
from gmark_rdf.sim.spawn import (
    LANE_CHANGE_S,
    WINDOW_M,
    WorldConfig,
    compute_positions,
    initial_state,
)

__all__ = [
    "FrameTruth",
    "SceneTruth",
    "WorldConfig",
    "pick_layout",
    "simulate_scene",
]

LOOKAHEAD_STEP_M = 2.5
CONVOY_SLACK_M = 10.0
LOOKAHEAD_N = 32


@dataclass(frozen=True, slots=True, kw_only=True)
class FrameTruth:
    """World-frame truth at one frame. ``boxes``: (N, 7) [x, y, z, l, w, h, yaw]; z = centre."""

    ids: np.ndarray = field(repr=False)
    classes: np.ndarray = field(repr=False)  # (N,) indices into agents.CLASSES
    boxes: FloatArray = field(repr=False)
    velocities_mps: FloatArray = field(repr=False)  # (N, 2) world frame


@dataclass(frozen=True, slots=True, kw_only=True)
class SceneTruth:
    """A simulated scene: per-frame truth; ``cav_ids[0]`` is CAV_EGO, then CAV_1, CAV_2, ..."""

    layout: str
    dt_s: float
    cav_ids: tuple[int, ...]
    frames: tuple[FrameTruth, ...] = field(repr=False)


def _lookahead_gaps(
    paths: list[Path],
    a: dict[str, np.ndarray],
    xy: FloatArray,
    movers: np.ndarray,
    offsets: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Gap to the first obstacle along each mover's own path (inf if none) and its speed."""
    n = len(movers)
    gaps = np.full(n, np.inf)
    lead_v = np.zeros(n)
    if n == 0:
        return gaps, lead_v
    steps = LOOKAHEAD_STEP_M * np.arange(1, LOOKAHEAD_N + 1)
    pts = np.zeros((n, LOOKAHEAD_N, 2))
    pidx = a["path"][movers].astype(int)
    for i in np.unique(pidx):
        m = pidx == i
        s = a["s"][movers][m][:, None] + steps[None, :]
        pts[m], _ = paths[i].sample(s, np.broadcast_to(offsets[m][:, None], s.shape))
    active = np.flatnonzero(a["active"] > 0)
    cls = a["cls"].astype(int)
    # Candidate pairs: obstacle centre within reach of the look-ahead and not behind the mover.
    rel = xy[active][None, :, :] - xy[movers][:, None, :]
    centre_d = np.hypot(rel[..., 0], rel[..., 1])
    ped = CLASS_INDEX["pedestrian"]
    relevant = (movers[:, None] != active[None, :]) & (
        centre_d < LOOKAHEAD_STEP_M * LOOKAHEAD_N + 8.0
    )
    # Pedestrians yield only to pedestrians; everyone else yields to everyone.
    relevant &= ~((cls[movers][:, None] == ped) & (cls[active][None, :] != ped))
    mi, oj = np.nonzero(relevant)
    if len(mi) == 0:
        return gaps, lead_v
    d = np.hypot(*(pts[mi] - xy[active[oj]][:, None, :]).transpose(2, 0, 1))  # (P, K)
    thresh = 0.5 * (a["w"][movers[mi]] + a["w"][active[oj]]) + 0.3
    hit = d < thresh[:, None]
    any_hit = hit.any(axis=1)
    mi, oj, first_k = mi[any_hit], oj[any_hit], hit[any_hit].argmax(axis=1)
    gap = (first_k + 1) * LOOKAHEAD_STEP_M - 0.5 * (a["l"][movers[mi]] + a["l"][active[oj]])
    order = np.lexsort((gap, mi))
    mi, oj, gap = mi[order], oj[order], gap[order]
    first = np.ones(len(mi), dtype=bool)
    first[1:] = mi[1:] != mi[:-1]
    gaps[mi[first]] = gap[first]
    lead_v[mi[first]] = a["v"][active[oj[first]]]
    return gaps, lead_v


def _step(
    road: Road,
    paths: list[Path],
    a: dict[str, np.ndarray],
    t_s: float,
    cfg: WorldConfig,
    rng: np.random.Generator,
    next_id: list[int],
    n_cavs: int,
) -> None:
    dt = cfg.dt_s
    xy, _ = compute_positions(paths, a)
    movers = np.flatnonzero((a["active"] > 0) & (a["static"] < 1))
    gaps, lead_v = _lookahead_gaps(paths, a, xy, movers, a["off"][movers])
    # A red signal is a standing obstacle at the stop line (unless too close to stop at 4 m/s^2).
    red = np.array(
        [
            paths[int(p)].signal_group >= 0 and not road.green(paths[int(p)].signal_group, t_s)
            for p in a["path"][movers]
        ],
        dtype=bool,
    )
    if red.any():
        stop = np.array([paths[int(p)].stop_s_m for p in a["path"][movers]])
        to_line = stop - a["s"][movers] - 0.5 * a["l"][movers]
        use = red & (to_line > 0.0) & (to_line < 90.0) & (to_line > a["v"][movers] ** 2 / 8.0)
        use &= to_line < gaps
        gaps[use], lead_v[use] = to_line[use], 0.0
    _keep_convoy_gaps(paths, a, xy)
    cls = [CLASSES[int(c)] for c in a["cls"][movers]]
    par = [IDM_BY_CLASS[c] for c in cls]
    acc = compute_idm_accel(
        speed_mps=a["v"][movers],
        desired_mps=a["v0"][movers],
        gap_m=gaps,
        lead_speed_mps=lead_v,
        accel_mps2=np.array([q.accel_mps2 for q in par]),
        decel_mps2=np.array([q.decel_mps2 for q in par]),
        headway_s=np.array([q.headway_s for q in par]),
        min_gap_m=np.array([q.min_gap_m for q in par]),
    )
    a["v"][movers] = np.maximum(0.0, a["v"][movers] + acc * dt)
    a["s"][movers] += a["v"][movers] * dt
    # Lane changes in progress.
    ch = movers[a["lc"][movers] < 1.0]
    a["lc"][ch] = np.minimum(1.0, a["lc"][ch] + dt / LANE_CHANGE_S)
    a["off"][ch] = a["off_from"][ch] + (a["off_to"][ch] - a["off_from"][ch]) * a["lc"][ch]
    _maybe_change_lanes(paths, a, xy, movers, gaps, cfg, rng)
    _retire_and_respawn(paths, a, xy, cfg, rng, next_id, n_cavs)


def _keep_convoy_gaps(paths: list[Path], a: dict[str, np.ndarray], xy: FloatArray) -> None:
    """Partners that follow or lead the ego (``keep_gap`` != 0) steer their desired speed to
    hold the initial along-track gap; while a partner has fallen more than ``CONVOY_SLACK_M``
    behind its place (held at a red light, cut off by traffic) the ego in turn steers toward
    that partner's speed: V2V4Real's two test vehicles were driven together."""
    _, ego_yaw = paths[int(a["path"][0])].sample(np.array([a["s"][0]]), 0.0)
    ego_dir = np.array([np.cos(ego_yaw[0]), np.sin(ego_yaw[0])])
    cruise = a["cruise"][0]
    ego_v0 = cruise
    for k in np.flatnonzero(a["keep_gap"] != 0.0):
        p = paths[int(a["path"][k])]
        if a["path"][k] == a["path"][0]:  # along the shared route, through its turns
            along = float(a["s"][k] - a["s"][0])
            along = (
                (along + p.length_m / 2.0) % p.length_m - p.length_m / 2.0 if p.closed else along
            )
        else:
            along = float((xy[k] - xy[0]) @ ego_dir)
        error = along - a["keep_gap"][k]  # > 0: too far ahead
        a["v0"][k] = float(np.clip(a["v"][0] - 0.15 * error + 0.5, 0.5, 1.3 * cruise + 0.5))
        if -error > CONVOY_SLACK_M:
            ego_v0 = min(ego_v0, a["v"][k] + 0.5 - 0.15 * (-error - CONVOY_SLACK_M))
    a["v0"][0] = float(np.clip(ego_v0, 0.5, cruise))


def _maybe_change_lanes(
    paths: list[Path],
    a: dict[str, np.ndarray],
    xy: FloatArray,
    movers: np.ndarray,
    gaps: FloatArray,
    cfg: WorldConfig,
    rng: np.random.Generator,
) -> None:
    p_try = cfg.lane_change_per_s * cfg.dt_s
    for j, i in enumerate(movers):
        p = paths[int(a["path"][i])]
        if len(p.lane_offsets_m) < 2 or a["lc"][i] < 1.0 or a["cls"][i] >= CLASS_INDEX["bicycle"]:
            continue
        blocked = gaps[j] < 40.0 and a["v"][i] < 0.85 * a["v0"][i]
        if rng.random() >= p_try * (4.0 if blocked else 1.0):
            continue
        lane = int(np.argmin(np.abs(np.array(p.lane_offsets_m) - a["off"][i])))
        target = lane + int(rng.choice([-1, 1]))
        if not 0 <= target < len(p.lane_offsets_m):
            continue
        off = p.lane_offsets_m[target]
        probe_s = a["s"][i] + np.arange(-20.0, 35.0, 2.5)
        pts, _ = p.sample(probe_s, off)
        others = np.flatnonzero((a["active"] > 0) & (np.arange(len(a["s"])) != i))
        d = np.linalg.norm(pts[:, None, :] - xy[None, others, :], axis=-1)
        if (d < 0.5 * (a["w"][i] + a["w"][others]) + 0.6).any():
            continue
        a["off_from"][i], a["off_to"][i], a["lc"][i] = a["off"][i], off, 0.0


def _nearest_s(path: Path, point: FloatArray) -> float:
    return float(path.s_m[int(np.argmin(np.hypot(*(path.xy - point).T)))])


def _retire_and_respawn(
    paths: list[Path],
    a: dict[str, np.ndarray],
    xy: FloatArray,
    cfg: WorldConfig,
    rng: np.random.Generator,
    next_id: list[int],
    n_cavs: int,
) -> None:
    ego = xy[0]
    _, ego_yaw = paths[int(a["path"][0])].sample(np.array([a["s"][0]]), 0.0)
    ego_dir = np.array([np.cos(ego_yaw[0]), np.sin(ego_yaw[0])])
    for i in np.flatnonzero(a["active"] > 0)[n_cavs:] if n_cavs else []:
        p = paths[int(a["path"][i])]
        rel = xy[i] - ego
        if np.hypot(*rel) < WINDOW_M and (p.closed or a["s"][i] < p.length_m - 0.5):
            continue
        if not p.closed:
            a["active"][i] = 0.0
            continue
        _, yaw = p.sample(np.array([a["s"][i]]), 0.0)
        leaving = (
            (rel @ ego_dir < 0.0)
            if a["static"][i] > 0
            else (rel @ np.array([np.cos(yaw[0]), np.sin(yaw[0])]) > 0.0)
        )
        if not leaving:
            continue
        s_ego = _nearest_s(p, ego)
        delta = (a["s"][i] - s_ego + p.length_m / 2.0) % p.length_m - p.length_m / 2.0
        s_new = s_ego - np.sign(delta) * (WINDOW_M - 15.0) * rng.uniform(0.85, 1.0)
        new_xy, _ = p.sample(np.array([s_new]), a["off"][i])
        others = np.flatnonzero(a["active"] > 0)
        if np.min(np.hypot(*(xy[others] - new_xy[0]).T)) < 12.0:
            continue
        cls = CLASSES[int(a["cls"][i])]
        a["l"][i], a["w"][i], a["h"][i] = sample_size(cls, rng)
        a["s"][i], a["id"][i] = s_new, next_id[0]
        a["v"][i] = 0.9 * a["v0"][i]
        a["off_from"][i] = a["off_to"][i] = a["off"][i]
        a["lc"][i] = 1.0
        next_id[0] += 1
    for i in np.flatnonzero(a["active"] < 1):
        if rng.random() > 0.1:
            continue
        kind = paths[int(a["path"][i])].kind
        starts = [
            k
            for k, q in enumerate(paths)
            if q.kind == kind and not q.closed and np.hypot(*(q.xy[0] - ego)) < WINDOW_M + 100.0
        ]
        if not starts:
            continue
        k = int(rng.choice(starts))
        start, _ = paths[k].sample(np.array([0.0]), 0.0)
        act = a["active"] > 0
        if act.any() and np.min(np.hypot(*(xy[act] - start[0]).T)) < 15.0:
            continue
        cls = CLASSES[int(a["cls"][i])]
        a["l"][i], a["w"][i], a["h"][i] = sample_size(cls, rng)
        a["path"][i], a["s"][i], a["off"][i] = k, 0.0, 0.0
        a["off_from"][i] = a["off_to"][i] = 0.0
        a["lc"][i], a["v"][i], a["active"][i] = 1.0, 0.8 * a["v0"][i], 1.0
        a["id"][i] = next_id[0]
        next_id[0] += 1


def _snapshot(
    paths: list[Path], a: dict[str, np.ndarray], prev_xy: dict[int, np.ndarray], dt: float
) -> FrameTruth:
    xy, yaw = compute_positions(paths, a)
    act = np.flatnonzero(a["active"] > 0)
    ids = a["id"][act].astype(np.int64)
    vel = np.array(
        [
            (xy[i] - prev_xy[int(a["id"][i])]) / dt
            if int(a["id"][i]) in prev_xy
            else a["v"][i] * np.array([np.cos(yaw[i]), np.sin(yaw[i])])
            for i in act
        ]
    )
    boxes = np.stack(
        [
            xy[act, 0],
            xy[act, 1],
            a["h"][act] / 2.0,
            a["l"][act],
            a["w"][act],
            a["h"][act],
            yaw[act],
        ],
        axis=1,
    )
    return FrameTruth(
        ids=ids,
        classes=a["cls"][act].astype(np.int64),
        boxes=boxes,
        velocities_mps=vel.reshape(-1, 2),
    )


def pick_layout(cfg: WorldConfig, rng: np.random.Generator) -> str:
    """Draw a layout name from ``cfg.layout_weights``."""
    names = [n for n, _ in cfg.layout_weights]
    weights = np.array([w for _, w in cfg.layout_weights], dtype=np.float64)
    return str(names[int(rng.choice(len(names), p=weights / weights.sum()))])


def simulate_scene(
    *,
    cfg: WorldConfig,
    seed: int,
    n_frames: int,
    n_cavs: int = 2,
    layout: str | None = None,
    density_scale: float | None = None,
    crossing_partner: bool | None = None,
) -> SceneTruth:
    """Simulate ``n_frames`` frames (after ``cfg.warmup_s`` of settling) with ``n_cavs`` CAVs.

    ``layout``, ``density_scale`` and ``crossing_partner`` (a kit's ``plan.plan_scenes``) are
    drawn from the seed when not given."""
    if n_frames < 1 or n_cavs < 1:
        raise ValueError("n_frames and n_cavs must be >= 1")
    rng = np.random.default_rng(seed)
    layout = layout or pick_layout(cfg, rng)
    road = build_road(layout, rng)
    paths = list(road.paths)
    st = initial_state(road, n_cavs, cfg, rng, density_scale, crossing_partner)
    a = st.arrays()
    next_id = [int(a["id"].max()) + 1]
    warm = round(cfg.warmup_s / cfg.dt_s)
    frames: list[FrameTruth] = []
    prev: dict[int, np.ndarray] = {}
    for step in range(warm + n_frames):
        _step(road, paths, a, step * cfg.dt_s, cfg, rng, next_id, n_cavs)
        if step >= warm - 1:
            xy, _ = compute_positions(paths, a)
            snap = _snapshot(paths, a, prev, cfg.dt_s)
            prev = {int(a["id"][i]): xy[i].copy() for i in np.flatnonzero(a["active"] > 0)}
            if step >= warm:
                frames.append(snap)
    return SceneTruth(
        layout=layout, dt_s=cfg.dt_s, cav_ids=tuple(range(n_cavs)), frames=tuple(frames)
    )
