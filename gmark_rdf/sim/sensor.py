"""LiDAR-like BEV sensor: azimuth rays, range limit, line-of-sight occlusion by boxes.

Each CAV casts ``n_rays`` rays uniformly in azimuth from its LiDAR origin; a ray stops at
the first box it meets (the CAV's own box is transparent). A box's *hits* are the rays that
stop on it within range; its *unoccluded hits* are the rays that would reach it if nothing
were in the way. ``visible_fraction = hits / unoccluded_hits`` measures partial occlusion.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gmark_rdf.sim.geometry import FloatArray, box_corners, wrap_angle


@dataclass(frozen=True, slots=True, kw_only=True)
class SensorConfig:
    """Ray-casting sensor. ``range_m[k]`` is CAV k's range (the last value repeats).

    Perception ("visible to CAV k"): at least ``min_hits`` rays stop on the box and its centre
    lies within ``range_m[k]``. Annotation (the box enters the kit's union list, like a human
    label): at least ``annotation_min_hits`` rays from some CAV within its range plus
    ``annotation_margin_m``. Boxes that are annotated but not perceived are the kit's
    "visible to neither" objects, as in the real kit.
    """

    range_m: tuple[float, ...] = (50.0, 72.0)
    n_rays: int = 2048
    min_hits: int = 1
    annotation_margin_m: float = 2.8
    height_aware: bool = True
    min_visible_height_m: float = 0.2
    annotation_min_hits: int = 1

    def __post_init__(self) -> None:
        if not self.range_m or any(r <= 0 for r in self.range_m):
            raise ValueError("SensorConfig.range_m must hold positive ranges in metres")
        if self.annotation_margin_m < 0:
            raise ValueError("annotation_margin_m must be >= 0 metres")
        if self.n_rays < 8 or self.min_hits < 1 or self.annotation_min_hits < 1:
            raise ValueError("n_rays must be >= 8 and min_hits, annotation_min_hits >= 1")

    def range_for(self, cav_index: int) -> float:
        """Sensor range of CAV ``cav_index`` (0 = ego)."""
        return self.range_m[min(cav_index, len(self.range_m) - 1)]


@dataclass(frozen=True, slots=True, kw_only=True)
class SensorReading:
    """Per-box ray statistics of one CAV: (N,) arrays aligned with the boxes given."""

    hits: np.ndarray = field(repr=False)
    unoccluded_hits: np.ndarray = field(repr=False)
    range_m: FloatArray = field(repr=False)  # centre distance from the sensor origin

    @property
    def visible_fraction(self) -> FloatArray:
        return np.where(
            self.unoccluded_hits > 0, self.hits / np.maximum(self.unoccluded_hits, 1), 0.0
        )


def compute_ray_hits(
    origin_xy: FloatArray,
    boxes: FloatArray,
    *,
    n_rays: int,
    max_range_m: float,
    exclude: np.ndarray | None = None,
    sensor_z_m: float | None = None,
    min_visible_height_m: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """(hits, unoccluded_hits) per box for rays from ``origin_xy``; ``exclude``: see-through."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    n = len(boxes)
    hits = np.zeros(n, dtype=np.int64)
    free = np.zeros(n, dtype=np.int64)
    if n == 0:
        return hits, free
    rel = boxes[:, 0:2] - np.asarray(origin_xy, dtype=np.float64)
    centre_d = np.hypot(rel[:, 0], rel[:, 1])
    radius = 0.5 * np.hypot(boxes[:, 3], boxes[:, 4])
    cand = (centre_d - radius) < max_range_m
    if exclude is not None:
        cand &= ~exclude
    idx = np.flatnonzero(cand)
    if len(idx) == 0:
        return hits, free
    b = boxes[idx]
    # Each box only meets the rays inside the azimuth span of its corners: build those pairs.
    corners = box_corners(b) - np.asarray(origin_xy, dtype=np.float64)
    centre_az = np.arctan2(rel[idx, 1], rel[idx, 0])
    corner_az = wrap_angle(np.arctan2(corners[..., 1], corners[..., 0]) - centre_az[:, None])
    step = 2.0 * np.pi / n_rays
    first_ray = np.ceil((centre_az + corner_az.min(axis=1) + np.pi) / step).astype(np.int64)
    last_ray = np.floor((centre_az + corner_az.max(axis=1) + np.pi) / step).astype(np.int64)
    count = np.clip(last_ray - first_ray + 1, 0, n_rays)
    box_of = np.repeat(np.arange(len(idx)), count)
    offsets = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    ray = (np.repeat(first_ray, count) + offsets) % n_rays
    az = -np.pi + ray * step
    c, s = np.cos(b[box_of, 6]), np.sin(b[box_of, 6])
    rx, ry = rel[idx[box_of], 0], rel[idx[box_of], 1]
    # Ray origin and direction in the box frame: o' = R^T (o - c), d' = R^T d.
    o_x, o_y = -(c * rx + s * ry), -(-s * rx + c * ry)
    dx, dy = np.cos(az), np.sin(az)
    d_x, d_y = dx * c + dy * s, -dx * s + dy * c
    hl, hw = b[box_of, 3] / 2.0, b[box_of, 4] / 2.0
    inv_x = 1.0 / np.where(np.abs(d_x) < 1e-12, 1e-12, d_x)
    inv_y = 1.0 / np.where(np.abs(d_y) < 1e-12, 1e-12, d_y)
    t1, t2 = (-hl - o_x) * inv_x, (hl - o_x) * inv_x
    t3, t4 = (-hw - o_y) * inv_y, (hw - o_y) * inv_y
    t_near = np.maximum(np.minimum(t1, t2), np.minimum(t3, t4))
    t_far = np.minimum(np.maximum(t1, t2), np.maximum(t3, t4))
    t_hit = np.maximum(t_near, 0.0)
    ok = (t_near <= t_far) & (t_far > 0.0) & (t_hit <= max_range_m)
    ray, box_of, t_hit = ray[ok], box_of[ok], t_hit[ok]
    free[idx] = np.bincount(box_of, minlength=len(idx))
    order = np.lexsort((t_hit, ray))
    ray, box_of, t_hit = ray[order], box_of[order], t_hit[order]
    first = np.ones(len(ray), dtype=bool)
    first[1:] = ray[1:] != ray[:-1]
    if sensor_z_m is None:  # flat BEV: the nearest box on a ray takes the return
        seen = first
    else:
        top = b[:, 2] + b[:, 5] / 2.0
        seen = _seen_over_roofs(ray, box_of, t_hit, top, sensor_z_m, min_visible_height_m, first)
    hits[idx] = np.bincount(box_of[seen], minlength=len(idx))
    return hits, free


def _seen_over_roofs(
    ray: np.ndarray,
    box_of: np.ndarray,
    t_hit: FloatArray,
    top_z: FloatArray,
    sensor_z_m: float,
    min_visible_m: float,
    first: np.ndarray,
) -> np.ndarray:
    """Height-aware line of sight along each ray (pairs sorted by ray, then distance).

    A nearer box j shadows, at distance t, everything below z_s - (z_s - top_j) t / t_j; box k
    is seen over it iff at least ``min_visible_m`` of it rises above that line, i.e.
    (z_s + min_visible_m - top_k) / t_k < every nearer a_j = (z_s - top_j) / t_j. So a LiDAR
    mounted above a sedan's roof sees the upper part of taller or farther vehicles behind it.
    """
    t = np.maximum(t_hit, 0.1)
    slope = (sensor_z_m - top_z[box_of]) / t
    need = (sensor_z_m + min_visible_m - top_z[box_of]) / t
    seg = np.cumsum(first) - 1
    span = float(np.ptp(slope)) + 1.0 if len(slope) else 1.0
    shifted = slope - seg * span  # later rays sit far below: a segmented running minimum
    running = np.minimum.accumulate(shifted) + seg * span
    prev_min = np.empty_like(running)
    prev_min[1:] = running[:-1]
    prev_min[first] = np.inf
    out: np.ndarray = need < prev_min
    return out


def compute_sensor_reading(
    sensor_pose: FloatArray,
    boxes: FloatArray,
    *,
    range_m: float,
    n_rays: int,
    own_box: int | None = None,
    height_aware: bool = True,
    min_visible_height_m: float = 0.0,
) -> SensorReading:
    """Ray statistics for a sensor at 4x4 pose ``sensor_pose`` (same frame as ``boxes``)."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    exclude = np.zeros(len(boxes), dtype=bool)
    if own_box is not None:
        exclude[own_box] = True
    origin = sensor_pose[:2, 3]
    hits, free = compute_ray_hits(
        origin,
        boxes,
        n_rays=n_rays,
        max_range_m=range_m,
        exclude=exclude,
        sensor_z_m=float(sensor_pose[2, 3]) if height_aware else None,
        min_visible_height_m=min_visible_height_m,
    )
    dist = np.hypot(boxes[:, 0] - origin[0], boxes[:, 1] - origin[1])
    return SensorReading(hits=hits, unoccluded_hits=free, range_m=dist)
