"""BEV geometry: box corners, angles, point-to-polyline distances, line-of-sight shadows.

Arrays: positions (N, 2) in metres; yaw (N,) radians; corners (N, 4, 2).

The scenes are small (tens of boxes), so each function is written as few numpy calls as it
can be: per-call overhead, not arithmetic, is what they cost. Helpers taking ``cos``/``sin``
let a caller share the trigonometry of one set of boxes between corners and containment.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from gmark_rdf.scene.model import FloatArray

BoolArray = np.ndarray
IntArray = np.ndarray

# corner k = centre + SL[k] * half-length axis + SW[k] * half-width axis, counter-clockwise
# from front-left
_SIGN_LENGTH = np.array([1.0, -1.0, -1.0, 1.0])
_SIGN_WIDTH = np.array([1.0, 1.0, -1.0, -1.0])


def compute_box_corners(
    xy: FloatArray, length_m: FloatArray, width_m: FloatArray, yaw_rad: FloatArray
) -> FloatArray:
    """(N, 4, 2) corners of oriented boxes, counter-clockwise from front-left."""
    return box_corners_cs(xy, length_m, width_m, np.cos(yaw_rad), np.sin(yaw_rad))


def box_corners_cs(
    xy: FloatArray, length_m: FloatArray, width_m: FloatArray, cos: FloatArray, sin: FloatArray
) -> FloatArray:
    """:func:`compute_box_corners` from the cosine and sine of the yaw."""
    half_l = (length_m / 2.0)[:, None] * _SIGN_LENGTH  # (N, 4) signed half lengths
    half_w = (width_m / 2.0)[:, None] * _SIGN_WIDTH
    out = np.empty((len(xy), 4, 2))
    c, s = cos[:, None], sin[:, None]
    np.add(half_l * c - half_w * s, xy[:, 0:1], out=out[..., 0])
    np.add(half_l * s + half_w * c, xy[:, 1:2], out=out[..., 1])
    return out


def wrap_angle(a: FloatArray) -> FloatArray:
    """Angles wrapped to [-pi, pi)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def compute_points_in_boxes(
    points: FloatArray,
    xy: FloatArray,
    length_m: FloatArray,
    width_m: FloatArray,
    yaw_rad: FloatArray,
    margin_m: float = 0.0,
) -> BoolArray:
    """(P, N) whether point p lies inside box n grown by ``margin_m`` on every side."""
    return points_in_boxes_cs(
        points, xy, length_m, width_m, np.cos(yaw_rad), np.sin(yaw_rad), margin_m
    )


def points_in_boxes_cs(
    points: FloatArray,
    xy: FloatArray,
    length_m: FloatArray,
    width_m: FloatArray,
    cos: FloatArray,
    sin: FloatArray,
    margin_m: float = 0.0,
) -> BoolArray:
    """:func:`compute_points_in_boxes` from the cosine and sine of the yaw."""
    dx = points[:, 0:1] - xy[:, 0]  # (P, N)
    dy = points[:, 1:2] - xy[:, 1]
    lon = dx * cos + dy * sin
    lat = -dx * sin + dy * cos
    inside: BoolArray = (np.abs(lon) <= length_m / 2 + margin_m) & (
        np.abs(lat) <= width_m / 2 + margin_m
    )
    return inside


def compute_polyline_distance(
    points: FloatArray, polyline: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Distance of (P, 2) points to a (K, 2) polyline's segments, and where along it.

    Returns ``(distance_m (P,), along (P,))`` where ``along`` is the fractional vertex index of
    the closest point (0 = first vertex). A one-vertex polyline is a point. K must be >= 1.
    """
    if len(polyline) == 1:
        d0 = points - polyline[0]
        return np.hypot(d0[:, 0], d0[:, 1]), np.zeros(len(points))
    return compute_polylines_distance(points, [polyline])[0]


def compute_polylines_distance(
    points: FloatArray, polylines: list[FloatArray]
) -> list[tuple[FloatArray, FloatArray]]:
    """:func:`compute_polyline_distance` to each of several polylines of >= 2 vertices, with
    the segments of all of them in one array (one pass instead of one per polyline)."""
    a = np.concatenate([p[:-1] for p in polylines])  # (S, 2) segment starts
    ab = np.concatenate([p[1:] - p[:-1] for p in polylines])
    ax, ay, abx, aby = a[:, 0], a[:, 1], ab[:, 0], ab[:, 1]
    len2 = abx * abx + aby * aby
    px, py = points[:, 0:1], points[:, 1:2]
    t = ((px - ax) * abx + (py - ay) * aby) / np.where(len2 > 0, len2, 1.0)  # (P, S)
    t = np.minimum(np.maximum(t, 0.0), 1.0)
    dist = np.hypot(px - (ax + t * abx), py - (ay + t * aby))
    rows = np.arange(len(points))
    out = []
    lo = 0
    for p in polylines:
        hi = lo + len(p) - 1
        seg = np.argmin(dist[:, lo:hi], axis=1)
        out.append((dist[rows, lo + seg], seg + t[rows, lo + seg]))
        lo = hi
    return out


class OccluderSectors(NamedTuple):
    """How each box looks from each viewpoint: (A, O) arrays, or rows of them (:meth:`take`)."""

    bearing: FloatArray  # angle of the box centre, radians
    distance: FloatArray  # centre distance, metres
    lo: FloatArray  # angular sector of the four corners, relative to ``bearing``; inf: no shadow
    hi: FloatArray
    far: FloatArray  # distance of the farthest corner

    def take(self, index: Any) -> OccluderSectors:
        """The same index applied to every array, e.g. one row per tested (viewpoint, target)."""
        return OccluderSectors(*(f[index] for f in self))


def compute_occluder_sectors(
    viewpoints: FloatArray, corners: FloatArray, centres: FloatArray, blockers: BoolArray
) -> OccluderSectors:
    """Bearing, distance and corner sector of (O,) boxes seen from (A, 2) viewpoints; boxes that
    may not block a viewpoint (``blockers`` (A, O) false) get an empty sector (``lo`` = inf)."""
    rel_c = corners[None] - viewpoints[:, None, None, :]  # (A, O, 4, 2)
    cx, cy = rel_c[..., 0], rel_c[..., 1]
    rel_o = centres[None] - viewpoints[:, None, :]  # (A, O, 2)
    ox, oy = rel_o[..., 0], rel_o[..., 1]
    bearing = np.arctan2(oy, ox)
    delta = wrap_angle(np.arctan2(cy, cx) - bearing[..., None])  # (A, O, 4)
    return OccluderSectors(
        bearing=bearing,
        distance=np.hypot(ox, oy),
        lo=np.where(blockers, np.minimum.reduce(delta, axis=2), np.inf),
        hi=np.maximum.reduce(delta, axis=2),
        far=np.maximum.reduce(np.hypot(cx, cy), axis=2),
    )


def compute_shadow_hits(
    sectors: OccluderSectors, target_bearing: FloatArray, target_distance: FloatArray
) -> BoolArray:
    """Whether box o shadows a target: the target's bearing lies inside o's corner sector and it
    is farther than o's farthest corner. ``sectors`` arrays (..., O) broadcast against the
    targets' (...) arrays with a trailing occluder axis, giving (..., O)."""
    dt = wrap_angle(target_bearing[..., None] - sectors.bearing)
    hit: BoolArray = (
        (dt >= sectors.lo) & (dt <= sectors.hi) & (target_distance[..., None] > sectors.far)
    )
    return hit


def compute_shadowing(
    viewpoints: FloatArray,
    corners: FloatArray,
    centres: FloatArray,
    targets: FloatArray,
    blockers: BoolArray,
) -> FloatArray:
    """Which boxes shadow which target points, as seen from each of several viewpoints.

    ``viewpoints`` (A, 2); ``corners`` (O, 4, 2) and ``centres`` (O, 2) are the candidate
    occluders, ``targets`` (T, 2) the points tested, ``blockers`` (A, O) which occluders may cast
    a shadow for each viewpoint. A target is shadowed by box o when its bearing lies inside the
    angular sector of o's four corners and it is farther than o's farthest corner. Returns an
    (A, T, O) array of the occluders' centre distances where they shadow the target and ``inf``
    elsewhere, so ``argmin`` along the last axis names the nearest occluder.
    """
    sectors = compute_occluder_sectors(viewpoints, corners, centres, blockers)
    rel_t = targets[None] - viewpoints[:, None, :]  # (A, T, 2)
    hit = compute_shadow_hits(
        sectors.take(np.s_[:, None, :]),
        np.arctan2(rel_t[..., 1], rel_t[..., 0]),
        np.hypot(rel_t[..., 0], rel_t[..., 1]),
    )
    return np.where(hit, sectors.distance[:, None, :], np.inf)
