"""BEV geometry: box corners, angles, point-to-polyline distances, line-of-sight shadows.

Arrays: positions (N, 2) in metres; yaw (N,) radians; corners (N, 4, 2).

The scenes are small (tens of boxes), so each function is written as few numpy calls as it
can be, on arrays whose innermost axis is the long one (boxes, points): per-call and per-row
overhead, not arithmetic, is what they cost. Helpers taking ``cos``/``sin`` let a caller share
the trigonometry of one set of boxes between corners and containment.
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
    outline = compute_box_outline(xy, length_m, width_m, np.cos(yaw_rad), np.sin(yaw_rad))
    corners: FloatArray = outline[:, :4].transpose(2, 1, 0)
    return corners


def compute_box_outline(
    xy: FloatArray, length_m: FloatArray, width_m: FloatArray, cos: FloatArray, sin: FloatArray
) -> FloatArray:
    """(2, 5, N) x and y of each box's four corners (as :func:`compute_box_corners`) and, as
    row 4, of its centre: the layout :func:`compute_occluder_sectors` works in, the boxes
    innermost. Takes the cosine and sine of the yaw."""
    half_l = _SIGN_LENGTH[:, None] * (length_m / 2.0)  # (4, N) signed half lengths
    half_w = _SIGN_WIDTH[:, None] * (width_m / 2.0)
    out = np.empty((2, 5, len(xy)))
    x, y = xy[:, 0], xy[:, 1]
    np.add(half_l * cos - half_w * sin, x, out=out[0, :4])
    np.add(half_l * sin + half_w * cos, y, out=out[1, :4])
    out[0, 4], out[1, 4] = x, y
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
    lat = dy * cos - dx * sin  # exactly -dx * sin + dy * cos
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
    d, along = compute_polylines_distance(points, [polyline])
    return d[:, 0], along[:, 0]


def compute_polylines_distance(
    points: FloatArray, polylines: list[FloatArray]
) -> tuple[FloatArray, FloatArray]:
    """:func:`compute_polyline_distance` to each of M polylines of >= 2 vertices at once:
    ``(distance_m (P, M), along (P, M))``. Shorter polylines are padded with segments that
    never win."""
    m = len(polylines)
    n_seg = [len(p) - 1 for p in polylines]
    s_max = max(n_seg)
    vertices = np.zeros((m, s_max + 1, 2))
    for k, p in enumerate(polylines):
        vertices[k, : len(p)] = p
    a = vertices[:, :-1]  # segment starts
    ab = vertices[:, 1:] - a  # segment vectors
    # (M, S, 1) segment terms against (P,) point coordinates: (M, S, P), points innermost
    ax, ay, abx, aby = a[..., 0, None], a[..., 1, None], ab[..., 0, None], ab[..., 1, None]
    len2 = abx * abx + aby * aby
    px, py = points[:, 0], points[:, 1]
    t = ((px - ax) * abx + (py - ay) * aby) / np.where(len2 > 0, len2, 1.0)
    t = np.minimum(np.maximum(t, 0.0), 1.0)
    dist = np.hypot(px - (ax + t * abx), py - (ay + t * aby))
    if min(n_seg) < s_max:
        dist[np.arange(s_max) >= np.array(n_seg)[:, None]] = np.inf  # the padding
    seg = dist.argmin(axis=1)  # (M, P)
    lines, cols = np.arange(m)[:, None], np.arange(len(points))
    return dist[lines, seg, cols].T, (seg + t[lines, seg, cols]).T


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
    viewpoints: FloatArray, outline: FloatArray, blockers: BoolArray
) -> OccluderSectors:
    """Bearing, distance and corner sector of boxes (``outline`` (2, 5, O), see
    :func:`compute_box_outline`) seen from (A, 2) viewpoints; boxes that may not block a
    viewpoint (``blockers`` (A, O) false) get an empty sector (``lo`` = inf)."""
    rel = outline[:, None] - viewpoints.T[:, :, None, None]  # (2, A, 5, O)
    angle = np.arctan2(rel[1], rel[0])  # (A, 5, O)
    dist = np.hypot(rel[0], rel[1])
    bearing = angle[:, 4]
    delta = wrap_angle(angle[:, :4] - bearing[:, None])  # (A, 4, O)
    return OccluderSectors(
        bearing=bearing,
        distance=dist[:, 4],
        lo=np.where(blockers, np.minimum.reduce(delta, axis=1), np.inf),
        hi=np.maximum.reduce(delta, axis=1),
        far=np.maximum.reduce(dist[:, :4], axis=1),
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
    outline = np.empty((2, 5, len(centres)))
    outline[:, :4] = corners.transpose(2, 1, 0)
    outline[:, 4] = centres.T
    sectors = compute_occluder_sectors(viewpoints, outline, blockers)
    rel_t = targets[None] - viewpoints[:, None, :]  # (A, T, 2)
    hit = compute_shadow_hits(
        sectors.take(np.s_[:, None, :]),
        np.arctan2(rel_t[..., 1], rel_t[..., 0]),
        np.hypot(rel_t[..., 0], rel_t[..., 1]),
    )
    return np.where(hit, sectors.distance[:, None, :], np.inf)
