"""Initial traffic: CAV placement (convoy or crossing partners), vehicles, parked cars, VRUs.

Also holds the mutable per-agent state arrays and the agent positions on their paths.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from gmark_rdf.sim.agents import CLASS_INDEX, SPEED_FACTOR, VRU_SPEED_MPS, sample_size
from gmark_rdf.sim.geometry import FloatArray
from gmark_rdf.sim.roads import LAYOUTS, Path, Road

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
    vehicles_per_lane_km: float = 3.8
    density_log_sigma: float = 1.0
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
    partner_gap_m: tuple[float, float] = (5.0, 25.0)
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


class State:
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
                "cruise",
            )
        }

    def add(self, **values: float) -> None:
        values.setdefault("cruise", values.get("v0", 0.0))  # the free desired speed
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
    st: State,
    paths: list[Path],
    crossing: bool | None = None,
) -> None:
    """CAV_EGO, then each partner: a convoy partner on the ego's route ``partner_gap_m``
    ahead or behind, or (intersections) a partner on a crossing arm. ``crossing`` decides for
    the first partner (``None``: drawn with ``partner_crossing_prob``, as for the others)."""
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
    for k in range(1, n_cavs):
        for _attempt in range(50):
            cross = rng.random() < cfg.partner_crossing_prob
            if k == 1 and crossing is not None:
                cross = crossing
            if road.layout == "intersection" and cross:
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
    # Convoy partners start at the ego's speed and desire the ego's speed: two test vehicles
    # driven together (apart, they drifted up to ~100 m during the warm-up alone).
    first = len(st.cols["v"]) - len(placed)
    for k in range(1, len(placed)):
        if gaps[k] != 0.0:
            st.cols["v0"][first + k] = st.cols["cruise"][first + k] = st.cols["v0"][first]
            st.cols["v"][first + k] = st.cols["v"][first]


def _spawn_kind(
    path_idx: int,
    path: Path,
    kind_density_per_m: float,
    cls_fn: Callable[[], str],
    v0_fn: Callable[[str], float],
    rng: np.random.Generator,
    st: State,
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


def _between_convoy(a: dict[str, np.ndarray], n_cavs: int) -> np.ndarray:
    """Agents starting in the ego's lane between it and a convoy partner: the two test vehicles
    set off with a clear lane between them (traffic may still cut in later)."""
    out = np.zeros(len(a["s"]), dtype=bool)
    same_lane = (a["path"] == a["path"][0]) & (np.abs(a["off"] - a["off"][0]) < 1.0)
    for k in range(1, n_cavs):
        if a["keep_gap"][k] != 0.0 and a["path"][k] == a["path"][0]:
            lo, hi = sorted((a["s"][0], a["s"][k]))
            out |= same_lane & (a["s"] > lo - 8.0) & (a["s"] < hi + 8.0)
    out[:n_cavs] = False
    return out


def initial_state(
    road: Road,
    n_cavs: int,
    cfg: WorldConfig,
    rng: np.random.Generator,
    density_scale: float | None = None,
    crossing: bool | None = None,
) -> State:
    """Agents at the start: CAVs (``crossing``: see ``_place_cavs``), then traffic at
    ``density_scale`` times the configured densities (drawn from the scene log-normal when
    ``None``)."""
    st = State()
    paths = list(road.paths)
    _place_cavs(road, n_cavs, cfg, rng, st, paths, crossing)
    density = (
        float(np.exp(rng.normal(0.0, cfg.density_log_sigma)))
        if density_scale is None
        else density_scale
    )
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
    xy, _ = compute_positions(paths, a)
    keep = _remove_overlaps(a, xy) & ~_between_convoy(a, n_cavs)
    keep &= np.hypot(*(xy - xy[0]).T) < WINDOW_M
    keep[:n_cavs] = True
    for key, col in st.cols.items():
        st.cols[key] = [v for v, k in zip(col, keep, strict=True) if k]
    return st


def compute_positions(paths: list[Path], a: dict[str, np.ndarray]) -> tuple[FloatArray, FloatArray]:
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
