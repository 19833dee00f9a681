"""Road layouts: highway, urban intersection with signals, curved loop road.

A layout is a set of directed paths (dense polylines). Vehicles drive on a path at a lateral
offset ``offset_m`` (to the right of the travel direction, i.e. +y of the path's own frame);
parallel lanes share one reference path, so a lane change is a change of offset.
Closed paths wrap (a ring road; the long straight highway wraps 4 km away from the CAVs).
Intersection routes are open: an agent that reaches the end re-enters at a free route start.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gmark_rdf.sim.geometry import FloatArray

LANE_WIDTH_M = 3.6
LAYOUTS: tuple[str, ...] = ("highway", "intersection", "curved")
# Curb cross-section beyond the outermost lane edge: bike lane, parking strip, sidewalk.
BIKE_OFFSET_M = 0.8
PARK_OFFSET_M = 2.6
WALK_OFFSET_M = 5.0


@dataclass(frozen=True, slots=True, kw_only=True)
class Path:
    """A directed polyline. ``xy``: (M, 2) metres; ``s_m``: (M,) arc length; ``heading_rad``."""

    name: str
    xy: FloatArray = field(repr=False)
    closed: bool
    kind: str  # "lane" (motor vehicles), "bike", "walk"
    lane_offsets_m: tuple[float, ...] = (0.0,)
    signal_group: int = -1  # -1: no signal; else which green phase applies
    stop_s_m: float = -1.0  # arc length of the stop line (signalised routes)
    s_m: FloatArray = field(init=False, repr=False)
    heading_rad: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.xy.ndim != 2 or self.xy.shape[1] != 2 or len(self.xy) < 2:
            raise ValueError("Path.xy must be an (M>=2, 2) array of points in metres")
        pts = np.vstack([self.xy, self.xy[:1]]) if self.closed else self.xy
        seg = np.diff(pts, axis=0)
        s = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
        heading = np.unwrap(np.arctan2(seg[:, 1], seg[:, 0]))
        heading = np.concatenate([heading, heading[-1:]])
        object.__setattr__(self, "s_m", s)
        object.__setattr__(self, "heading_rad", heading)
        object.__setattr__(self, "xy", pts)

    @property
    def length_m(self) -> float:
        return float(self.s_m[-1])

    def sample(
        self, s_m: FloatArray, offset_m: FloatArray | float = 0.0
    ) -> tuple[FloatArray, FloatArray]:
        """Positions (K, 2) and headings (K,) at arc lengths ``s_m`` and lateral offsets."""
        s = np.asarray(s_m, dtype=np.float64)
        s = np.mod(s, self.length_m) if self.closed else np.clip(s, 0.0, self.length_m)
        x = np.interp(s, self.s_m, self.xy[:, 0])
        y = np.interp(s, self.s_m, self.xy[:, 1])
        heading = np.interp(s, self.s_m, self.heading_rad)
        off = np.asarray(offset_m, dtype=np.float64)
        # Right-hand normal of heading h in this convention: (-sin h, cos h).
        xy = np.stack([x - off * np.sin(heading), y + off * np.cos(heading)], axis=-1)
        return xy, heading


@dataclass(frozen=True, slots=True, kw_only=True)
class Road:
    """One layout: its paths and the signal cycle (intersection only)."""

    layout: str
    paths: tuple[Path, ...]
    signal_cycle_s: float = 0.0
    signal_offset_s: float = 0.0

    def green(self, group: int, t_s: float) -> bool:
        """True if signal group ``group`` (0 or 1) may enter at time ``t_s``."""
        if group < 0 or self.signal_cycle_s <= 0.0:
            return True
        phase = ((t_s + self.signal_offset_s) % self.signal_cycle_s) / self.signal_cycle_s
        # Each group: 45 % green, then 5 % all-red clearance.
        return (phase < 0.45) if group == 0 else (0.5 <= phase < 0.95)


def _line(start: tuple[float, float], end: tuple[float, float], step_m: float = 2.0) -> FloatArray:
    length = float(np.hypot(end[0] - start[0], end[1] - start[1]))
    n = max(2, int(length / step_m) + 1)
    t = np.linspace(0.0, 1.0, n)
    return np.stack(
        [start[0] + t * (end[0] - start[0]), start[1] + t * (end[1] - start[1])], axis=1
    )


def _offset_polyline(xy: FloatArray, offset_m: float) -> FloatArray:
    seg = np.diff(xy, axis=0)
    heading = np.arctan2(seg[:, 1], seg[:, 0])
    heading = np.concatenate([heading, heading[-1:]])
    return np.stack(
        [xy[:, 0] - offset_m * np.sin(heading), xy[:, 1] + offset_m * np.cos(heading)], 1
    )


def build_highway(lanes_per_direction: int, length_m: float = 4000.0) -> Road:
    """Straight divided highway along x; right-hand traffic; lanes at +y for the +x direction."""
    half = length_m / 2.0
    lanes = tuple(0.8 + LANE_WIDTH_M * (k + 0.5) for k in range(lanes_per_direction))
    edge = 0.8 + LANE_WIDTH_M * lanes_per_direction
    paths = [
        Path(
            name="hw_east",
            xy=_line((-half, 0.0), (half, 0.0), 5.0),
            closed=True,
            kind="lane",
            lane_offsets_m=lanes,
        ),
        Path(
            name="hw_west",
            xy=_line((half, 0.0), (-half, 0.0), 5.0),
            closed=True,
            kind="lane",
            lane_offsets_m=lanes,
        ),
        Path(
            name="hw_shoulder_e",
            xy=_line((-half, 0.0), (half, 0.0), 5.0),
            closed=True,
            kind="parking",
            lane_offsets_m=(edge + PARK_OFFSET_M,),
        ),
        Path(
            name="hw_shoulder_w",
            xy=_line((half, 0.0), (-half, 0.0), 5.0),
            closed=True,
            kind="parking",
            lane_offsets_m=(edge + PARK_OFFSET_M,),
        ),
    ]
    return Road(layout="highway", paths=tuple(paths))


def build_curved(lanes_per_direction: int, radius_m: float, waviness: float) -> Road:
    """Closed loop with varying curvature: r(phi) = R (1 + waviness sin 3 phi)."""
    phi = np.linspace(0.0, 2.0 * np.pi, 1400, endpoint=False)
    r = radius_m * (1.0 + waviness * np.sin(3.0 * phi))
    ring = np.stack([r * np.cos(phi), r * np.sin(phi)], axis=1)
    lanes = tuple(0.5 + LANE_WIDTH_M * (k + 0.5) for k in range(lanes_per_direction))
    edge = 0.5 + LANE_WIDTH_M * lanes_per_direction
    fwd, rev = ring, ring[::-1].copy()
    paths: list[Path] = []
    for tag, xy in (("cw", fwd), ("ccw", rev)):
        paths.append(
            Path(name=f"loop_{tag}", xy=xy, closed=True, kind="lane", lane_offsets_m=lanes)
        )
        paths.append(
            Path(
                name=f"loop_park_{tag}",
                xy=xy,
                closed=True,
                kind="parking",
                lane_offsets_m=(edge + PARK_OFFSET_M,),
            )
        )
        walk = _offset_polyline(xy, edge + WALK_OFFSET_M)
        paths.append(Path(name=f"loop_walk_{tag}", xy=walk, closed=True, kind="walk"))
        paths.append(
            Path(name=f"loop_walk_{tag}_r", xy=walk[::-1].copy(), closed=True, kind="walk")
        )
        paths.append(
            Path(
                name=f"loop_bike_{tag}",
                xy=xy,
                closed=True,
                kind="bike",
                lane_offsets_m=(edge + BIKE_OFFSET_M,),
            )
        )
    return Road(layout="curved", paths=tuple(paths))


def _rot(xy: FloatArray, angle_rad: float) -> FloatArray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    out: FloatArray = xy @ np.array([[c, s], [-s, c]])
    return out


def build_intersection(
    arm_m: float = 520.0, stop_m: float = 16.0, cycle_s: float = 40.0, offset_s: float = 0.0
) -> Road:
    """Four-arm signalised crossing of two 2+2-lane roads at the origin.

    Routes per arm: straight from both lanes, right turn from the right lane, left turn from
    the left lane (quarter-circle connectors). Parking along each approach, sidewalks on both
    sides and crosswalks just outside the stop lines.
    """
    lane = (0.3 + LANE_WIDTH_M * 0.5, 0.3 + LANE_WIDTH_M * 1.5)
    edge = 0.3 + 2 * LANE_WIDTH_M
    paths: list[Path] = []
    for arm in range(4):  # arm k: traffic enters travelling at heading k * 90 deg
        ang = arm * np.pi / 2.0
        group = arm % 2
        for lane_idx, d in enumerate(lane):
            approach = _line((-arm_m, d), (-stop_m, d))
            moves = [("s", _line((-stop_m, d), (arm_m, d)))]
            if lane_idx == 1:  # right turn to heading +90 (toward +y), stays at offset d
                r = stop_m - d
                th = np.linspace(-np.pi / 2, 0.0, 12)
                arc = np.stack(
                    [-stop_m + r * np.sin(th + np.pi / 2), d + r - r * np.cos(th + np.pi / 2)], 1
                )
                moves.append(("r", np.vstack([arc, _line((-d, stop_m), (-d, arm_m))[1:]])))
            else:  # left turn to heading -90 (toward -y)
                r = stop_m + d
                th = np.linspace(0.0, np.pi / 2, 16)
                arc = np.stack([-stop_m + r * np.sin(th), d - r + r * np.cos(th)], 1)
                moves.append(("l", np.vstack([arc, _line((d, -stop_m), (d, -arm_m))[1:]])))
            for tag, rest in moves:
                xy = _rot(np.vstack([approach, rest[1:]]), ang)
                p = Path(
                    name=f"x{arm}{tag}{lane_idx}",
                    xy=xy,
                    closed=False,
                    kind="lane",
                    signal_group=group,
                    stop_s_m=arm_m - stop_m,
                )
                paths.append(p)
        park = _rot(
            _line((-arm_m, edge + PARK_OFFSET_M), (-stop_m - 12.0, edge + PARK_OFFSET_M)), ang
        )
        paths.append(Path(name=f"x{arm}park", xy=park, closed=False, kind="parking"))
        far = _rot(_line((stop_m + 12.0, edge + PARK_OFFSET_M), (arm_m, edge + PARK_OFFSET_M)), ang)
        paths.append(Path(name=f"x{arm}park_far", xy=far, closed=False, kind="parking"))
        for side in (edge + WALK_OFFSET_M, -edge - WALK_OFFSET_M):
            walk = _rot(_line((-arm_m * 0.5, side), (-edge - WALK_OFFSET_M, side)), ang)
            paths.append(Path(name=f"x{arm}walk{side:+.0f}", xy=walk, closed=False, kind="walk"))
            paths.append(
                Path(
                    name=f"x{arm}walk{side:+.0f}r", xy=walk[::-1].copy(), closed=False, kind="walk"
                )
            )
        bike = _rot(_line((-arm_m, edge + BIKE_OFFSET_M), (arm_m, edge + BIKE_OFFSET_M)), ang)
        paths.append(Path(name=f"x{arm}bike", xy=bike, closed=False, kind="bike"))
        cross = _rot(
            _line(
                (-stop_m + 3.0, -edge - WALK_OFFSET_M), (-stop_m + 3.0, edge + WALK_OFFSET_M), 1.0
            ),
            ang,
        )
        paths.append(Path(name=f"x{arm}cross", xy=cross, closed=False, kind="walk"))
    return Road(
        layout="intersection", paths=tuple(paths), signal_cycle_s=cycle_s, signal_offset_s=offset_s
    )


# Lanes per direction. Fixed, not drawn: a drawn count (2-4, 1-2) doubled a scene's traffic at
# the same density and made a 20-scene kit's busiest frames a matter of luck.
HIGHWAY_LANES = 3
CURVED_LANES = 2


def build_road(layout: str, rng: np.random.Generator) -> Road:
    """Build one layout with seeded variations (curve radius and waviness, signal phase)."""
    if layout == "highway":
        return build_highway(HIGHWAY_LANES)
    if layout == "curved":
        return build_curved(
            CURVED_LANES, float(rng.uniform(180.0, 320.0)), float(rng.uniform(0.05, 0.2))
        )
    if layout == "intersection":
        return build_intersection(offset_s=float(rng.uniform(0.0, 40.0)))
    raise ValueError(f"unknown layout {layout!r}; use one of {', '.join(LAYOUTS)}")
