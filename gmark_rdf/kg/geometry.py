"""BEV geometry: box corners, angles, point-to-polyline distances, line-of-sight shadows.

Arrays: positions (N, 2) in metres; yaw (N,) radians; corners (N, 4, 2).

The scenes are small (tens of boxes), so each function is written as few numpy calls as it
can be, on arrays whose innermost axis is the long one (boxes, points): per-call and per-row
overhead, not arithmetic, is what they cost. A box's orientation travels as its *axes*
(:func:`compute_box_axes`), computed once per set of boxes and shared by corners,
containment and frame offsets; quantities that are used together are stacked on a leading
axis so that one indexing call selects all of them.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from gmark_rdf.scene.model import FloatArray

BoolArray = np.ndarray
IntArray = np.ndarray

# the outline's corner rows (front-left, front-right, rear-right, rear-left) counter-clockwise
# from front-left
_COUNTER_CLOCKWISE = [0, 3, 2, 1]


def compute_box_axes(yaw_rad: FloatArray) -> FloatArray:
    """(3, N) rows -sin, cos, sin of each yaw: rows 1:3 are each box's unit length axis
    (cos, sin), rows 0:2 its unit width axis (-sin, cos), which points to its left."""
    axes = np.empty((3, len(yaw_rad)))
    np.sin(yaw_rad, out=axes[2])
    np.cos(yaw_rad, out=axes[1])
    np.negative(axes[2], out=axes[0])
    return axes


def compute_box_corners(
    xy: FloatArray, length_m: FloatArray, width_m: FloatArray, yaw_rad: FloatArray
) -> FloatArray:
    """(N, 4, 2) corners of oriented boxes, counter-clockwise from front-left."""
    outline = compute_box_outline(xy, length_m / 2.0, width_m / 2.0, compute_box_axes(yaw_rad))
    corners: FloatArray = outline[:, _COUNTER_CLOCKWISE].transpose(2, 1, 0)
    return corners


def compute_box_outline(
    xy: FloatArray, half_length_m: FloatArray, half_width_m: FloatArray, axes: FloatArray
) -> FloatArray:
    """(2, 5, N) x and y of each box's four corners and, as row 4, of its centre: the layout
    :func:`compute_occluder_sectors` works in, the boxes innermost. Takes half sizes and the
    :func:`compute_box_axes` of the yaw. Corner = (±half length·length axis ± half width·width
    axis) + centre; rows 0-3 are the front-left, front-right, rear-right and rear-left corners
    (:func:`compute_box_corners` reorders them counter-clockwise)."""
    ms, c, s = axes
    hlc, hls = half_length_m * c, half_length_m * s
    hws, hwc = half_width_m * ms, half_width_m * c  # hws = -(half width · sin)
    out = np.empty((2, 5, len(xy)))
    x, y = out
    np.add(hlc, hws, out=x[0])  # front-left: hl·c - hw·s
    np.subtract(hlc, hws, out=x[1])  # front-right: hl·c + hw·s
    np.add(hls, hwc, out=y[0])
    np.subtract(hls, hwc, out=y[1])
    np.negative(out[:, 0:2], out=out[:, 2:4])  # the rear corners mirror the front ones
    xy_t = xy.T
    out[:, 0:4] += xy_t[:, None]
    out[:, 4] = xy_t
    return out


def wrap_angle(a: FloatArray) -> FloatArray:
    """Angles wrapped to [-pi, pi)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def compute_frame_offsets(offsets: FloatArray, axes: FloatArray) -> FloatArray:
    """(2, P, N) lateral and longitudinal components of (2, P, N) offsets (x, y) from N boxes,
    in each box's frame (:func:`compute_box_axes`): ``lat = dx·(-sin) + dy·cos``,
    ``lon = dx·cos + dy·sin``."""
    local: FloatArray = offsets[0] * axes[0:2, None] + offsets[1] * axes[1:3, None]
    return local


def compute_points_in_boxes(
    points: FloatArray,
    xy: FloatArray,
    length_m: FloatArray,
    width_m: FloatArray,
    yaw_rad: FloatArray,
    margin_m: float = 0.0,
) -> BoolArray:
    """(P, N) whether point p lies inside box n grown by ``margin_m`` on every side."""
    return ~compute_points_outside_boxes(
        points, xy, length_m / 2.0, width_m / 2.0, compute_box_axes(yaw_rad), margin_m
    )


def compute_points_outside_boxes(
    points: FloatArray,
    xy: FloatArray,
    half_length_m: FloatArray,
    half_width_m: FloatArray,
    axes: FloatArray,
    margin_m: float = 0.0,
) -> BoolArray:
    """(P, N) whether point p lies outside box n grown by ``margin_m`` on every side, from half
    sizes and :func:`compute_box_axes` (the negation of :func:`compute_points_in_boxes`)."""
    lat, lon = compute_frame_offsets(points.T[:, :, None] - xy.T[:, None, :], axes)
    outside: BoolArray = (np.abs(lat) > half_width_m + margin_m) | (
        np.abs(lon) > half_length_m + margin_m
    )
    return outside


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
    d, along = compute_polylines_distance(points, [polyline])
    return d[:, 0], along[:, 0]


def compute_polylines_distance(
    points: FloatArray, polylines: list[FloatArray]
) -> tuple[FloatArray, FloatArray]:
    """:func:`compute_polyline_distance` to each of M polylines of >= 2 vertices at once:
    ``(distance_m (P, M), along (P, M))``. Shorter polylines are padded with segments that
    never win."""
    n_seg = [len(p) - 1 for p in polylines]
    vertices = np.zeros((2, len(polylines), max(n_seg) + 1))
    for k, p in enumerate(polylines):
        vertices[:, k, : len(p)] = p.T
    return compute_vertices_distance(points, vertices, n_seg)


def compute_vertices_distance(
    points: FloatArray, vertices: FloatArray, n_seg: list[int]
) -> tuple[FloatArray, FloatArray]:
    """:func:`compute_polylines_distance` from the polylines' (2, M, S + 1) vertex x and y,
    polyline m using its first ``n_seg[m]`` >= 1 segments (the rest is padding)."""
    a = vertices[:, :, :-1, None]  # segment starts, (2, M, S, 1)
    ab = vertices[:, :, 1:, None] - a  # segment vectors
    # against the (2, P) point coordinates: (M, S, P), points innermost
    rel = points.T[:, None, None] - a
    len2 = ab[0] * ab[0] + ab[1] * ab[1]
    t = (rel[0] * ab[0] + rel[1] * ab[1]) / np.where(len2 > 0, len2, 1.0)
    t = np.minimum(np.maximum(t, 0.0), 1.0)
    foot = points.T[:, None, None] - (a + t * ab)  # point minus its foot on each segment
    dist = np.hypot(foot[0], foot[1])
    s_max = vertices.shape[2] - 1
    if min(n_seg) < s_max:
        dist[np.arange(s_max) >= np.array(n_seg)[:, None]] = np.inf  # the padding
    seg = dist.argmin(axis=1)  # (M, P)
    lines, cols = np.arange(len(n_seg))[:, None], np.arange(len(points))
    return np.minimum.reduce(dist, axis=1).T, (seg + t[lines, seg, cols]).T


class OccluderSectors(NamedTuple):
    """How each box looks from each viewpoint, as two stacked (k, A, O) arrays so that one
    indexing call selects every quantity (e.g. one row per tested (viewpoint, target))."""

    centre: FloatArray  # (2, A, O) bearing (radians) and distance (metres) of the box centre
    sector: FloatArray  # (3, A, O) lo, hi: angular sector of the four corners relative to the
    # bearing (lo = inf: the box casts no shadow); far: distance of the farthest corner

    def take(self, index: Any) -> OccluderSectors:
        """``index`` applied to the (A, O) axes of both arrays (``ta``, ``np.s_[:, None]``)."""
        key = (slice(None), *index) if isinstance(index, tuple) else (slice(None), index)
        return OccluderSectors(self.centre[key], self.sector[key])


def compute_occluder_sectors(
    viewpoints: FloatArray, outline: FloatArray, blockers: BoolArray
) -> OccluderSectors:
    """Bearing, distance and corner sector of boxes (``outline`` (2, 5, O), see
    :func:`compute_box_outline`) seen from (A, 2) viewpoints; boxes that may not block a
    viewpoint (``blockers`` (A, O) false) get an empty sector (``lo`` = inf)."""
    polar = compute_polar(viewpoints, outline.reshape(2, -1))
    polar = polar.reshape(2, len(viewpoints), *outline.shape[1:])
    return sectors_from_polar(polar, blockers)


def compute_polar(viewpoints: FloatArray, points: FloatArray) -> FloatArray:
    """(2, A, P) bearing (radians) and distance (metres) of (2, P) points seen from (A, 2)
    viewpoints: the polar coordinates every shadow test compares."""
    rel = points[:, None] - viewpoints.T[:, :, None]  # (2, A, P)
    polar = np.empty(rel.shape)
    np.arctan2(rel[1], rel[0], out=polar[0])
    np.hypot(rel[0], rel[1], out=polar[1])
    return polar


def sectors_from_polar(polar: FloatArray, blockers: BoolArray) -> OccluderSectors:
    """:func:`compute_occluder_sectors` from the (2, A, 5, O) polar outline
    (:func:`compute_polar` of :func:`compute_box_outline`'s points)."""
    angle, dist = polar
    delta = wrap_angle(angle[:, :4] - angle[:, 4:5])  # (A, 4, O)
    sector = np.empty((3, *blockers.shape))
    np.minimum.reduce(delta, axis=1, out=sector[0], initial=np.inf, where=blockers[:, None])
    np.maximum.reduce(delta, axis=1, out=sector[1])
    np.maximum.reduce(dist[:, :4], axis=1, out=sector[2])
    return OccluderSectors(polar[:, :, 4], sector)


def compute_shadow_hits(sectors: OccluderSectors, target: FloatArray) -> BoolArray:
    """Whether box o shadows a target: the target's bearing lies inside o's corner sector and it
    is farther than o's farthest corner. ``target`` (2, ...) holds the targets' bearings and
    distances; ``sectors`` arrays (k, ..., O) broadcast against them with a trailing occluder
    axis, giving (..., O)."""
    dt = wrap_angle(target[0][..., None] - sectors.centre[0])
    lo, hi, far = sectors.sector
    hit: BoolArray = (dt >= lo) & (dt <= hi) & (target[1][..., None] > far)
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
    n_box = len(centres)
    # the outline points (4 corners, centre: (2, 5, O)), then the targets, in one polar pass
    points = np.empty((2, 5 * n_box + len(targets)))
    outline = points[:, : 5 * n_box].reshape(2, 5, n_box)
    outline[:, :4] = corners.transpose(2, 1, 0)
    outline[:, 4] = centres.T
    points[:, 5 * n_box :] = targets.T
    polar = compute_polar(viewpoints, points)
    sectors = sectors_from_polar(
        polar[:, :, : 5 * n_box].reshape(2, len(viewpoints), 5, n_box), blockers
    )
    target = polar[:, :, 5 * n_box :]  # (2, A, T)
    hit = compute_shadow_hits(sectors.take(np.s_[:, None, :]), target)
    return np.where(hit, sectors.centre[1][:, None, :], np.inf)
