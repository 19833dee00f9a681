"""Geometric definitions of the V2V-GoT-QA labels (BENCHMARK.md §4), shared by the generator
(``gmark_rdf.bench.generate``) and the heads that reproduce them (``gmark_rdf.heads``).

    compute_box_corners_bev(boxes)             (N, 4, 2) corners of (N, ≥5) [x, y, l, w, yaw]
    compute_notable_objects(...)               list[Notable] in sentence order
    compute_occluders(...)                     box indices, nearest first

Positions are BEV (x, y) in metres in CAV_EGO's LiDAR frame of the current frame (x forward,
y > 0 to the right). ``rules`` (``gmark_rdf.qa.rules``) switches every official quirk.
"""

from __future__ import annotations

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
    asker_heading: np.ndarray | None = None,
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
    asker_heading: np.ndarray | None = None,
    radius_m: float = NOTABLE_RADIUS_M,
) -> list[Notable]:
    """Every box passing the notable tests of ``compute_notable_objects`` (min distance to a
    step < ``radius_m``, not the asker, not behind), one per id, by ascending min distance."""
    cen = np.asarray(centers, dtype=np.float64).reshape(-1, 2)
    te = np.asarray(te30, dtype=np.float64).reshape(-1, 2)
    if len(cen) == 0 or len(te) == 0:
        return []
    ax, ay = float(asker_xy[0]), float(asker_xy[1])
    d = np.linalg.norm(cen[:, None, :] - te[None, :, :], axis=2)  # (N, S)
    step = d.argmin(axis=1)
    dmin = d[np.arange(len(cen)), step]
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
    # by (first step reaching the min, distance): the order the official loop inserts ids in
    for i in sorted(np.flatnonzero(ok).tolist(), key=lambda i: (int(step[i]), float(dmin[i]))):
        oid = int(ids[i])
        if oid not in best or float(dmin[i]) < best[oid].distance_m:
            best[oid] = Notable(
                index=i, object_id=oid, distance_m=float(dmin[i]), step=int(step[i])
            )
    return sorted(best.values(), key=lambda n: n.distance_m)


def _normalize(angles: np.ndarray) -> np.ndarray:
    out = angles.copy()
    out[out < -np.pi] += 2 * np.pi
    out[out > np.pi] -= 2 * np.pi
    return out


def _sector(
    viewpoint: np.ndarray, corners: np.ndarray, rules: Rules
) -> tuple[float, float, float, float] | None:
    """(rotation, min angle, max angle, min distance) of the shadow behind one box, or None when
    the box surrounds the viewpoint (all four quadrants; the official code asserts there)."""
    ang = np.arctan2(corners[:, 1] - viewpoint[1], corners[:, 0] - viewpoint[0])
    quad = set(((np.where(ang < 0, ang + 2 * np.pi, ang)) / (np.pi / 2)).astype(np.int64) + 1)
    rot = 0.0
    if 2 in quad and 3 in quad:
        if 1 in quad and 4 in quad:
            return None
        if 1 in quad:
            rot = np.pi
        elif 4 in quad:
            rot = 0.0 if rules.wrap_case_without_rotation else np.pi / 2
        else:
            rot = np.pi / 2
    rotated = _normalize(ang + rot)
    dmax = float(np.max(np.linalg.norm(corners - viewpoint, axis=1)))
    return rot, float(rotated.min()), float(rotated.max()), dmax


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
    dist = np.linalg.norm(cen - vp, axis=1)
    view = np.arctan2(cen[:, 1] - vp[1], cen[:, 0] - vp[0])
    shadowed = np.zeros(len(cen), dtype=bool)
    occluders: list[int] = []
    for i in np.argsort(dist, kind="stable"):
        if dist[i] < OCCLUDER_MIN_DIST_M or shadowed[i]:
            continue
        sector = _sector(vp, np.asarray(corners[i], np.float64), rules)
        if sector is None:
            continue
        occluders.append(int(i))
        rot, lo, hi, dmin = sector
        a = view + rot
        if not rules.view_angle_not_normalized:
            a = _normalize(a)
        shadowed |= (a >= lo) & (a <= hi) & (dist > dmin)
        if len(occluders) == limit:
            break
    return occluders
