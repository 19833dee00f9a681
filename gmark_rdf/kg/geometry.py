"""BEV geometry: box corners, angles, point-to-polyline distances, line-of-sight shadows.

Arrays: positions (N, 2) in metres; yaw (N,) radians; corners (N, 4, 2).
"""

from __future__ import annotations

import numpy as np

from gmark_rdf.scene.model import FloatArray

BoolArray = np.ndarray
IntArray = np.ndarray


def compute_box_corners(
    xy: FloatArray, length_m: FloatArray, width_m: FloatArray, yaw_rad: FloatArray
) -> FloatArray:
    """(N, 4, 2) corners of oriented boxes, counter-clockwise from front-left."""
    half = np.stack([length_m / 2.0, width_m / 2.0], axis=-1)  # (N, 2)
    signs = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
    local = signs[None, :, :] * half[:, None, :]  # (N, 4, 2)
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    rx = local[..., 0] * c[:, None] - local[..., 1] * s[:, None]
    ry = local[..., 0] * s[:, None] + local[..., 1] * c[:, None]
    return np.stack([rx, ry], axis=-1) + xy[:, None, :]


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
    d = points[:, None, :] - xy[None, :, :]
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    lon = d[..., 0] * c + d[..., 1] * s
    lat = -d[..., 0] * s + d[..., 1] * c
    return (np.abs(lon) <= length_m / 2 + margin_m) & (np.abs(lat) <= width_m / 2 + margin_m)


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
    a = polyline[:-1]  # (S, 2)
    ab = polyline[1:] - a
    len2 = np.einsum("ij,ij->i", ab, ab)
    ap = points[:, None, :] - a[None, :, :]  # (P, S, 2)
    t = np.einsum("psk,sk->ps", ap, ab) / np.where(len2 > 0, len2, 1.0)
    t = np.clip(t, 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]
    off = points[:, None, :] - closest
    dist = np.hypot(off[..., 0], off[..., 1])  # (P, S)
    seg = np.argmin(dist, axis=1)
    rows = np.arange(len(points))
    return dist[rows, seg], seg + t[rows, seg]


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
    v = viewpoints[:, None, :]
    rel_c = corners[None] - viewpoints[:, None, None, :]  # (A, O, 4, 2)
    ang_c = np.arctan2(rel_c[..., 1], rel_c[..., 0])  # (A, O, 4)
    rel_o = centres[None] - v  # (A, O, 2)
    ang_o = np.arctan2(rel_o[..., 1], rel_o[..., 0])  # (A, O)
    delta = wrap_angle(ang_c - ang_o[..., None])
    lo, hi = delta.min(axis=2), delta.max(axis=2)  # (A, O)
    far = np.hypot(rel_c[..., 0], rel_c[..., 1]).max(axis=2)  # (A, O)
    rel_t = targets[None] - v  # (A, T, 2)
    ang_t = np.arctan2(rel_t[..., 1], rel_t[..., 0])  # (A, T)
    r_t = np.hypot(rel_t[..., 0], rel_t[..., 1])
    dt = wrap_angle(ang_t[:, :, None] - ang_o[:, None, :])  # (A, T, O)
    hit = (
        (dt >= lo[:, None, :])
        & (dt <= hi[:, None, :])
        & (r_t[:, :, None] > far[:, None, :])
        & blockers[:, None, :]
    )
    return np.where(hit, np.hypot(rel_o[..., 0], rel_o[..., 1])[:, None, :], np.inf)
