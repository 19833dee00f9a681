"""Geometric definitions of the V2V-GoT-QA labels (BENCHMARK.md §4), shared by the generator
(``gmark_rdf.bench.generate``) and the heads that reproduce them (``gmark_rdf.heads``).

    compute_box_corners_bev(boxes)             (N, 4, 2) corners of (N, ≥5) [x, y, l, w, yaw]
    compute_notable_objects(...)               list[Notable] in sentence order
    compute_occluders(...)                     box indices, nearest first

Positions are BEV (x, y) in metres in CAV_EGO's LiDAR frame of the current frame (x forward,
y > 0 to the right). ``rules`` (``gmark_rdf.qa.rules``) switches every official quirk.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from gmark_rdf.qa.rules import Rules

NOTABLE_RADIUS_M = 10.0
ASKER_EXCLUSION_M = 2.0
MAX_ANSWER_OBJECTS = 3
OCCLUDER_MIN_DIST_M = 3.0
OTHER_CAV_MATCH_M = 1.0


def compute_box_corners_bev(boxes: np.ndarray) -> np.ndarray:
    """(N, 4, 2) BEV corners of boxes given as (N, ≥5) [x, y, l, w, yaw_rad] columns 0..4."""
    b = np.asarray(boxes, dtype=np.float64)
    if b.ndim == 1:
        b = b[None]
    x, y, length, w, yaw = b[:, 0], b[:, 1], b[:, 2], b[:, 3], b[:, 4]
    local = np.array([[0.5, 0.5], [0.5, -0.5], [-0.5, -0.5], [-0.5, 0.5]])
    dx = local[None, :, 0] * length[:, None]
    dy = local[None, :, 1] * w[:, None]
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    return np.stack([x[:, None] + c * dx - s * dy, y[:, None] + s * dx + c * dy], axis=2)


_LOCAL_CORNERS = ((0.5, 0.5), (0.5, -0.5), (-0.5, -0.5), (-0.5, 0.5))


def box_corners_one(x: float, y: float, length: float, w: float, t: float) -> list[list[float]]:
    """One box's :func:`compute_box_corners_bev` on Python floats (centre, length, width, yaw):
    the same expressions in the same order, for the small-table path of the occluder sweep."""
    c, s = math.cos(t), math.sin(t)
    return [
        [x + c * (lx * length) - s * (ly * w), y + s * (lx * length) + c * (ly * w)]
        for lx, ly in _LOCAL_CORNERS
    ]


@dataclass(frozen=True, slots=True, kw_only=True)
class Notable:
    """A notable object: index into the frame's boxes, min distance to a waypoint, its step."""

    index: int
    object_id: int
    distance_m: float
    step: int


def compute_notable_objects(
    te30: np.ndarray,
    centers: np.ndarray,
    ids: np.ndarray,
    asker_xy: np.ndarray,
    *,
    rules: Rules,
    asker_heading: np.ndarray | tuple[float, float] | None = None,
    radius_m: float = NOTABLE_RADIUS_M,
    limit: int = MAX_ANSWER_OBJECTS,
) -> list[Notable]:
    """Notable objects near a 30-step future ``te30`` (30, 2) among ``centers`` (N, 2).

    Per step s, boxes by ascending distance to te30[s], up to the first d ≥ 10 m; skip boxes
    within 2 m of the asker (official quirk test) and behind it; keep per id the minimum d and
    the first step reaching it (the official per-step loop replaces an id's entry only when
    strictly smaller). Keep the ``limit`` smallest (stable), ordered by x² + y² (sentence
    order). ``radius_m`` / ``limit`` other than 10 m / 3 list wider candidate sets (the heads).
    """
    ranked = compute_notable_ranking(
        te30, centers, ids, asker_xy, rules=rules, asker_heading=asker_heading, radius_m=radius_m
    )[:limit]
    cen = np.asarray(centers, dtype=np.float64).reshape(-1, 2)
    return sorted(ranked, key=lambda n: cen[n.index, 0] ** 2 + cen[n.index, 1] ** 2)


def compute_notable_ranking(
    te30: np.ndarray,
    centers: np.ndarray,
    ids: np.ndarray,
    asker_xy: np.ndarray,
    *,
    rules: Rules,
    asker_heading: np.ndarray | tuple[float, float] | None = None,
    radius_m: float = NOTABLE_RADIUS_M,
) -> list[Notable]:
    """Every box passing the notable tests of ``compute_notable_objects`` (min distance to a
    step < ``radius_m``, not the asker, not behind), one per id, by ascending min distance."""
    cen = np.asarray(centers, dtype=np.float64).reshape(-1, 2)
    te = np.asarray(te30, dtype=np.float64).reshape(-1, 2)
    if len(cen) == 0 or len(te) == 0:
        return []
    ax, ay = float(asker_xy[0]), float(asker_xy[1])
    # (N, S): np.linalg.norm's expression sqrt(dx² + dy²), on contiguous (N, S) operands (a
    # reduction over a trailing axis of two runs numpy's inner loop once per pair)
    dx = cen[:, 0:1] - te[:, 0]
    dy = cen[:, 1:2] - te[:, 1]
    dx *= dx
    dy *= dy
    dx += dy
    d = np.sqrt(dx, out=dx)
    step = d.argmin(axis=1)
    dmin = np.minimum.reduce(d, axis=1)  # the value at ``step``
    gx, gy = cen[:, 0], cen[:, 1]
    if rules.asker_exclusion_quirk:
        near = np.hypot(gx - ax - ay, gy - ay) < ASKER_EXCLUSION_M
    else:
        near = np.hypot(gx - ax, gy - ay) < ASKER_EXCLUSION_M
    if rules.behind_along_ego_x or asker_heading is None:
        behind = gx < ax
    else:
        behind = (gx - ax) * asker_heading[0] + (gy - ay) * asker_heading[1] < 0
    ok = (dmin < radius_m) & ~near & ~behind
    best: dict[int, Notable] = {}
    steps, dmins, id_list = step.tolist(), dmin.tolist(), np.asarray(ids).tolist()
    # by (first step reaching the min, distance): the order the official loop inserts ids in
    for i in sorted(ok.nonzero()[0].tolist(), key=lambda i: (steps[i], dmins[i])):
        oid = int(id_list[i])
        if oid not in best or dmins[i] < best[oid].distance_m:
            best[oid] = Notable(index=i, object_id=oid, distance_m=dmins[i], step=steps[i])
    return sorted(best.values(), key=lambda n: n.distance_m)


def _normalize(angles: np.ndarray) -> np.ndarray:
    """Angles in [-pi, 2 pi] (a bearing plus a rotation) moved into [-pi, pi]: +2 pi below -pi,
    then -2 pi above pi (the official generator's two in-place steps, as one expression)."""
    two_pi = 2 * np.pi
    return np.where(
        angles < -np.pi, angles + two_pi, np.where(angles > np.pi, angles - two_pi, angles)
    )


def compute_sectors(
    viewpoint: np.ndarray, corners: np.ndarray, rules: Rules
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per box (N,): (rotation, min angle, max angle, farthest corner distance, valid) of the
    shadow behind each of ``corners`` (N, 4, 2) seen from ``viewpoint`` (2,), all boxes at once;
    ``valid`` is false where the box surrounds the viewpoint (its corners in all four quadrants;
    the official code asserts there). The rotation brings a sector that straddles the ±pi cut
    into one piece: pi when its corners lie in quadrants 1, 2 and 3, pi/2 in 2, 3 (and 4, unless
    ``rules.wrap_case_without_rotation``)."""
    rel_x = corners[:, :, 0] - viewpoint[0]
    rel_y = corners[:, :, 1] - viewpoint[1]
    ang = np.arctan2(rel_y, rel_x)  # (N, 4)
    quad = (np.where(ang < 0, ang + 2 * np.pi, ang) / (np.pi / 2)).astype(np.int64)
    has = (quad[:, :, None] == np.arange(4)).any(axis=1)  # (N, 4): quadrants 1..4 present
    q1, q2, q3, q4 = has.T
    wrap = q2 & q3
    rot = np.where(
        wrap & q1,
        np.pi,
        np.where(wrap & q4, 0.0 if rules.wrap_case_without_rotation else np.pi / 2,
                 np.where(wrap, np.pi / 2, 0.0)),
    )
    rotated = _normalize(ang + rot[:, None])
    far = np.sqrt(rel_x * rel_x + rel_y * rel_y).max(axis=1)
    return rot, rotated.min(axis=1), rotated.max(axis=1), far, ~(wrap & q1 & q4)


# Up to this many boxes the occluder sweep runs on Python floats (``math.atan2`` and ``sqrt``
# give numpy's values bit for bit; tests hold both paths equal): numpy's per-call cost, not
# arithmetic, is what a sweep over a few tens of boxes pays. Above it, on (N, N) arrays.
LOOP_OCCLUDER_BOXES = 64


def compute_occluders(
    viewpoint: np.ndarray,
    centers: np.ndarray,
    corners: np.ndarray,
    *,
    rules: Rules,
    limit: int = MAX_ANSWER_OBJECTS,
) -> list[int]:
    """Occluder indices, nearest first, at most ``limit`` (BEV ``centers`` (N, 2), ``corners``
    (N, 4, 2)).

    Boxes by centre distance to the viewpoint, skipping < 3 m; the next box not yet shadowed
    becomes an occluder; its corner sector shadows every box whose centre angle lies inside it
    (inclusive) and whose distance exceeds the occluder's farthest corner.
    """
    vp = np.asarray(viewpoint, dtype=np.float64)
    cen = np.asarray(centers, dtype=np.float64).reshape(-1, 2)
    if len(cen) <= LOOP_OCCLUDER_BOXES:
        corner_list = np.asarray(corners, np.float64).tolist()
        return occluders_loop(vp.tolist(), cen.tolist(), corner_list.__getitem__, rules, limit)
    return _occluders_array(vp, cen, np.asarray(corners, np.float64), rules, limit)


def _occluders_array(
    vp: np.ndarray, cen: np.ndarray, corners: np.ndarray, rules: Rules, limit: int
) -> list[int]:
    """:func:`compute_occluders` on arrays: every box's sector and what it would shadow at once
    (N x N), then the sweep over lists."""
    dist = np.linalg.norm(cen - vp, axis=1)
    view = np.arctan2(cen[:, 1] - vp[1], cen[:, 0] - vp[0])
    rot, lo, hi, far, valid = compute_sectors(vp, corners, rules)
    a = view[None, :] + rot[:, None]  # (occluder, box)
    if not rules.view_angle_not_normalized:
        a = _normalize(a)
    shadows = ((a >= lo[:, None]) & (a <= hi[:, None]) & (dist[None, :] > far[:, None])).tolist()
    usable = (valid & (dist >= OCCLUDER_MIN_DIST_M)).tolist()
    shadowed = [False] * len(cen)
    occluders: list[int] = []
    for i in np.argsort(dist, kind="stable").tolist():
        if not usable[i] or shadowed[i]:
            continue
        occluders.append(i)
        if len(occluders) == limit:
            break
        shadowed = [s or h for s, h in zip(shadowed, shadows[i], strict=True)]
    return occluders


def occluders_loop(
    vp: list[float],
    centers: list[list[float]],
    corners_of: Callable[[int], list[list[float]]],
    rules: Rules,
    limit: int,
) -> list[int]:
    """:func:`compute_occluders` on Python floats (viewpoint, N centres, box i's 4 corners as
    ``corners_of(i)``, asked only for the boxes the sweep reaches): the same expressions, a
    box's sector computed when the sweep reaches it, and only boxes not yet shadowed tested."""
    vx, vy = vp
    pi, two_pi, quarter = math.pi, 2 * math.pi, math.pi / 2
    neg_pi = -pi
    normalize = not rules.view_angle_not_normalized
    wrap_rot = 0.0 if rules.wrap_case_without_rotation else quarter
    dist = [math.sqrt((x - vx) * (x - vx) + (y - vy) * (y - vy)) for x, y in centers]
    view = [math.atan2(y - vy, x - vx) for x, y in centers]
    shadowed = [False] * len(centers)
    occluders: list[int] = []
    for i in sorted(range(len(centers)), key=dist.__getitem__):
        if dist[i] < OCCLUDER_MIN_DIST_M or shadowed[i]:
            continue
        corners = corners_of(i)
        ang = [math.atan2(y - vy, x - vx) for x, y in corners]
        quad = {int((a + two_pi if a < 0 else a) / quarter) for a in ang}
        rot = 0.0
        if 1 in quad and 2 in quad:
            if 0 in quad and 3 in quad:
                continue  # the box surrounds the viewpoint
            rot = pi if 0 in quad else wrap_rot if 3 in quad else quarter
        occluders.append(i)
        if len(occluders) == limit:
            break  # the last occluder's shadow is never needed
        rotated = [_wrap_once(a + rot) for a in ang]
        lo, hi = min(rotated), max(rotated)
        far = max([math.sqrt((x - vx) * (x - vx) + (y - vy) * (y - vy)) for x, y in corners])
        for j, d in enumerate(dist):
            if shadowed[j] or not d > far:  # shadowed stays shadowed; too near to be
                continue
            a = view[j] + rot
            if normalize:  # _wrap_once, inline
                if a < neg_pi:
                    a = a + two_pi
                elif a > pi:
                    a = a - two_pi
            if lo <= a <= hi:
                shadowed[j] = True
    return occluders


def _wrap_once(a: float) -> float:
    """:func:`_normalize` of one angle."""
    if a < -math.pi:
        return a + 2 * math.pi
    if a > math.pi:
        return a - 2 * math.pi
    return a
