"""Seeded BEV traffic simulation at 10 Hz: spawning, IDM car following, lane changes, signals.

``simulate_scene`` returns the ground-truth world state of every frame; sensing and
detection are separate stages (``sensor``, ``detection``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gmark_rdf.sim.agents import (
    CLASS_INDEX,
    CLASSES,
    IDM_BY_CLASS,
    SPEED_FACTOR,
    VRU_SPEED_MPS,
    compute_idm_accel,
    sample_size,
)
from gmark_rdf.sim.geometry import FloatArray
from gmark_rdf.sim.roads import LAYOUTS, Path, Road, build_road

LOOKAHEAD_STEP_M = 2.5
LOOKAHEAD_N = 32
LANE_CHANGE_S = 4.0
# Agents are simulated in a window around CAV_EGO; leaving it, they are recycled (new id) at the
# window's far side on their own path, which keeps traffic density steady around the CAVs.
WINDOW_M = 300.0


@dataclass(frozen=True, slots=True, kw_only=True)
class WorldConfig:
    """Traffic generation. Densities are scene means; each scene scales them by a log-normal."""

    dt_s: float = 0.1
    warmup_s: float = 6.0
    layout_weights: tuple[tuple[str, float], ...] = (
        ("highway", 0.35),
        ("intersection", 0.4),
        ("curved", 0.25),
    )
    vehicles_per_lane_km: float = 5.8
    density_log_sigma: float = 0.8
    truck_share: float = 0.06
    bus_share: float = 0.015
    motorcycle_share: float = 0.02
    parked_occupancy: tuple[float, float] = (0.02, 0.18)
    pedestrians_per_100m: float = 0.3
    cyclists_per_km: float = 3.0
    car_speed_mps: tuple[tuple[str, float], ...] = (
        ("highway", 28.0),
        ("intersection", 12.5),
        ("curved", 19.0),
    )
    partner_gap_m: tuple[float, float] = (5.0, 35.0)
    partner_crossing_prob: float = 0.15
    lane_change_per_s: float = 0.06

    def __post_init__(self) -> None:
        names = [n for n, _ in self.layout_weights]
        if not names or any(n not in LAYOUTS for n in names):
            raise ValueError(f"layout_weights must name layouts from {LAYOUTS}")
        if (
            any(w < 0 for _, w in self.layout_weights)
            or sum(w for _, w in self.layout_weights) <= 0
        ):
            raise ValueError("layout_weights must be non-negative with a positive sum")
        if self.dt_s <= 0 or self.warmup_s < 0 or self.vehicles_per_lane_km < 0:
            raise ValueError("dt_s must be > 0, warmup_s and vehicles_per_lane_km >= 0")
        if not 0 < self.partner_gap_m[0] <= self.partner_gap_m[1]:
            raise ValueError("partner_gap_m must be (min, max) with 0 < min <= max")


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


class _State:
    """Mutable per-agent arrays of a running simulation (internal to this module)."""

    def __init__(self) -> None:
        self.cols: dict[str, list[float]] = {
            k: []
            for k in (
                "path",
                "s",
                "off",
                "off_from",
                "off_to",
                "lc",
                "v",
                "v0",
                "cls",
                "l",
                "w",
                "h",
                "active",
                "static",
                "id",
                "keep_gap",
            )
        }

    def add(self, **values: float) -> None:
        for key, col in self.cols.items():
            col.append(float(values.get(key, 0.0)))

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v, dtype=np.float64) for k, v in self.cols.items()}


def _pick_class(cfg: WorldConfig, rng: np.random.Generator) -> str:
    u = rng.random()
    for name, share in (
        ("truck", cfg.truck_share),
        ("bus", cfg.bus_share),
        ("motorcycle", cfg.motorcycle_share),
    ):
        if u < share:
            return name
        u -= share
    return "car"


def _speed(layout: str, cfg: WorldConfig) -> float:
    return dict(cfg.car_speed_mps)[layout]


def _place_cavs(
    road: Road,
    n_cavs: int,
    cfg: WorldConfig,
    rng: np.random.Generator,
    st: _State,
    paths: list[Path],
) -> None:
    lane_paths = [i for i, p in enumerate(paths) if p.kind == "lane"]
    v0 = _speed(road.layout, cfg)
    if road.layout == "intersection":
        ego_path = int(rng.choice(lane_paths))
        ego_s = paths[ego_path].stop_s_m - rng.uniform(30.0, 110.0)
    else:
        ego_path = lane_paths[0]
        ego_s = rng.uniform(0.0, paths[ego_path].length_m) if paths[ego_path].closed else 1200.0
        ego_s = 1200.0 if road.layout == "highway" else ego_s
    offs = paths[ego_path].lane_offsets_m
    ego_off = float(rng.choice(offs))
    placed = [(ego_path, ego_s, ego_off)]
    gaps = [0.0]
    for _ in range(1, n_cavs):
        for _attempt in range(50):
            if road.layout == "intersection" and rng.random() < cfg.partner_crossing_prob:
                arm = int(paths[ego_path].name[1])
                cross_arm = (arm + int(rng.choice([1, 3]))) % 4
                cands = [i for i in lane_paths if paths[i].name[1] == str(cross_arm)]
                pi = int(rng.choice(cands))
                s = paths[pi].stop_s_m - rng.uniform(20.0, 90.0)
                gap = 0.0
            else:
                pi = ego_path  # a convoy partner takes the ego's route (same turn)
                gap = rng.uniform(*cfg.partner_gap_m) * (1 if rng.random() < 0.5 else -1)
                s = ego_s + gap
            off = float(rng.choice(paths[pi].lane_offsets_m))
            xy, _ = paths[pi].sample(np.array([s]), off)
            clear = all(
                np.hypot(*(xy[0] - paths[q].sample(np.array([qs]), qo)[0][0])) > 9.0
                for q, qs, qo in placed
            )
            if clear and s > 0:
                placed.append((pi, s, off))
                gaps.append(gap)
                break
        else:
            raise ValueError(
                "could not place the partner CAVs; lower agents or widen partner_gap_m"
            )
    for k, (pi, s, off) in enumerate(placed):
        length, width, height = sample_size("car", rng)
        st.add(
            path=pi,
            s=s,
            off=off,
            off_from=off,
            off_to=off,
            lc=1.0,
            v=v0 * rng.uniform(0.7, 0.95),
            v0=v0 * rng.uniform(0.9, 1.05),
            cls=0,
            l=length,
            w=width,
            h=height,
            active=1,
            static=0,
            id=k,
            keep_gap=gaps[k],
        )
    for k in range(1, len(placed)):  # convoy partners drive at the ego's desired speed
        if gaps[k] != 0.0:
            st.cols["v0"][-len(placed) + k] = st.cols["v0"][-len(placed)]


def _spawn_kind(
    path_idx: int,
    path: Path,
    kind_density_per_m: float,
    cls_fn,
    v0_fn,
    rng: np.random.Generator,
    st: _State,
    next_id: list[int],
    static: bool,
    offsets: tuple[float, ...],
) -> None:
    for off in offsets:
        if kind_density_per_m <= 0:
            continue
        s = rng.uniform(0.0, 1.0 / kind_density_per_m)
        while s < path.length_m:
            cls = cls_fn()
            length, width, height = sample_size(cls, rng)
            v0 = 0.0 if static else v0_fn(cls)
            st.add(
                path=path_idx,
                s=s,
                off=off,
                off_from=off,
                off_to=off,
                lc=1.0,
                v=v0 * rng.uniform(0.6, 1.0),
                v0=v0,
                cls=CLASS_INDEX[cls],
                l=length,
                w=width,
                h=height,
                active=1,
                static=1 if static else 0,
                id=next_id[0],
            )
            next_id[0] += 1
            s += length + rng.exponential(max(0.5, 1.0 / kind_density_per_m - length))


def _remove_overlaps(a: dict[str, np.ndarray], xy: FloatArray) -> np.ndarray:
    """Keep-mask dropping agents whose footprint overlaps an earlier (kept) agent."""
    keep = np.ones(len(xy), dtype=bool)
    for j in range(len(xy)):
        if not keep[j]:
            continue
        d = np.hypot(*(xy[j + 1 :] - xy[j]).T)
        clash = d < 0.5 * (a["l"][j + 1 :] + a["l"][j]) * 0.9 + 0.5
        clash &= d < 0.5 * (a["l"][j] + a["l"][j + 1 :]) + 1.0
        keep[j + 1 :] &= ~(
            clash
            & (
                d
                < np.maximum(a["w"][j], a["w"][j + 1 :])
                + 2.0 * (np.abs(a["off"][j] - a["off"][j + 1 :]) < 1.0) * 10.0
            )
        )
    return keep


def _initial_state(road: Road, n_cavs: int, cfg: WorldConfig, rng: np.random.Generator) -> _State:
    st = _State()
    paths = list(road.paths)
    _place_cavs(road, n_cavs, cfg, rng, st, paths)
    density = float(np.exp(rng.normal(0.0, cfg.density_log_sigma)))
    occupancy = float(rng.uniform(*cfg.parked_occupancy))
    v_car = _speed(road.layout, cfg)
    next_id = [n_cavs]
    for i, p in enumerate(paths):
        if p.kind == "lane":
            # Intersection routes share approach lanes two by two (straight + turn).
            share = 0.35 if road.layout == "intersection" else 1.0
            dens = cfg.vehicles_per_lane_km * density * share / 1000.0
            _spawn_kind(
                i,
                p,
                dens,
                lambda: _pick_class(cfg, rng),
                lambda c: v_car * SPEED_FACTOR[c] * rng.uniform(0.85, 1.1),
                rng,
                st,
                next_id,
                False,
                p.lane_offsets_m,
            )
        elif p.kind == "parking":
            dens = occupancy / 7.5 if road.layout != "highway" else 0.0015 * density
            _spawn_kind(
                i,
                p,
                dens,
                lambda: "car" if rng.random() > 0.06 else "truck",
                lambda c: 0.0,
                rng,
                st,
                next_id,
                True,
                p.lane_offsets_m,
            )
        elif p.kind == "walk":
            dens = cfg.pedestrians_per_100m * density / 100.0
            _spawn_kind(
                i,
                p,
                dens * (0.15 if p.name.endswith("cross") else 1.0),
                lambda: "pedestrian",
                lambda c: rng.uniform(*VRU_SPEED_MPS[c]),
                rng,
                st,
                next_id,
                False,
                p.lane_offsets_m,
            )
        elif p.kind == "bike":
            dens = cfg.cyclists_per_km * density / 1000.0
            _spawn_kind(
                i,
                p,
                dens,
                lambda: "bicycle",
                lambda c: rng.uniform(*VRU_SPEED_MPS[c]),
                rng,
                st,
                next_id,
                False,
                p.lane_offsets_m,
            )
    a = st.arrays()
    xy, _ = _positions(paths, a)
    keep = _remove_overlaps(a, xy)
    keep &= np.hypot(*(xy - xy[0]).T) < WINDOW_M
    keep[:n_cavs] = True
    for key, col in st.cols.items():
        st.cols[key] = [v for v, k in zip(col, keep, strict=True) if k]
    return st


def _positions(paths: list[Path], a: dict[str, np.ndarray]) -> tuple[FloatArray, FloatArray]:
    """World (N, 2) centres and (N,) yaws of every agent, including lane-change drift."""
    n = len(a["s"])
    xy = np.zeros((n, 2))
    yaw = np.zeros(n)
    pidx = a["path"].astype(int)
    for i in np.unique(pidx):
        m = pidx == i
        xy[m], yaw[m] = paths[i].sample(a["s"][m], a["off"][m])
    changing = a["lc"] < 1.0
    if changing.any():
        lateral_mps = (a["off_to"] - a["off_from"]) / LANE_CHANGE_S
        yaw[changing] += np.arctan2(lateral_mps[changing], np.maximum(a["v"][changing], 1.0))
    return xy, yaw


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
    xy, _ = _positions(paths, a)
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
    hold the initial along-track gap, as V2V4Real's two test vehicles were driven together."""
    _, ego_yaw = paths[int(a["path"][0])].sample(np.array([a["s"][0]]), 0.0)
    ego_dir = np.array([np.cos(ego_yaw[0]), np.sin(ego_yaw[0])])
    for k in np.flatnonzero(a["keep_gap"] != 0.0):
        along = float((xy[k] - xy[0]) @ ego_dir)
        error = along - a["keep_gap"][k]  # > 0: too far ahead
        a["v0"][k] = float(np.clip(a["v"][0] - 0.15 * error + 0.5, 0.5, 1.3 * a["v0"][0] + 0.5))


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
    xy, yaw = _positions(paths, a)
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
    *, cfg: WorldConfig, seed: int, n_frames: int, n_cavs: int = 2, layout: str | None = None
) -> SceneTruth:
    """Simulate ``n_frames`` frames (after ``cfg.warmup_s`` of settling) with ``n_cavs`` CAVs."""
    if n_frames < 1 or n_cavs < 1:
        raise ValueError("n_frames and n_cavs must be >= 1")
    rng = np.random.default_rng(seed)
    layout = layout or pick_layout(cfg, rng)
    road = build_road(layout, rng)
    paths = list(road.paths)
    st = _initial_state(road, n_cavs, cfg, rng)
    a = st.arrays()
    next_id = [int(a["id"].max()) + 1]
    warm = round(cfg.warmup_s / cfg.dt_s)
    frames: list[FrameTruth] = []
    prev: dict[int, np.ndarray] = {}
    for step in range(warm + n_frames):
        _step(road, paths, a, step * cfg.dt_s, cfg, rng, next_id, n_cavs)
        if step >= warm - 1:
            xy, _ = _positions(paths, a)
            snap = _snapshot(paths, a, prev, cfg.dt_s)
            prev = {int(a["id"][i]): xy[i].copy() for i in np.flatnonzero(a["active"] > 0)}
            if step >= warm:
                frames.append(snap)
    return SceneTruth(
        layout=layout, dt_s=cfg.dt_s, cav_ids=tuple(range(n_cavs)), frames=tuple(frames)
    )
