"""NQ9 head: the asker's planned trajectory, held back to keep a gap behind objects on its path.

Gap keeping (``compute_gap_plan``), all along the planned path (the polyline from the asker's
location through its waypoints, extended straight past the last one for projection):

1. every obstacle's predicted position at each waypoint time is projected onto the path, giving
   its arc length s_obj(t) and its lateral distance;
2. an obstacle constrains waypoint t when it is inside the corridor (lateral distance below
   ``corridor_half_width_m``) at t and was ahead of the asker at t = 0 (s_obj(0) > 0, lateral
   distance below the corridor too, so cars merging from beside or behind are not followed);
3. the asker's arc length at t becomes min(s_plan(t), s_obj(t) − ``gap_m``), never negative, and
   made non-decreasing by a backward running minimum (the vehicle never reverses);
4. the new arc lengths are mapped back onto the planned path, so the geometry (and steering)
   of the plan is kept and only its speed profile changes.

A plan that no obstacle constrains is returned unchanged — in this benchmark the reference
answer is the asker's own plan, so the head leaves it alone unless an object predicted on the
path would come closer than ``gap_m`` (centre to centre; a 4.6 m car touches a 4 m ego box at
4.3 m).

``answer_nq9``: the plan comes from the scene (the asker's shared planned trajectory, latency
compensated, at the question's asker location, at 0.5 s steps whatever step it was shared at),
the obstacles from the asker's object table with
the motion head's predictions (``gmark_rdf.heads.motion``); the NQ8 context is not needed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from gmark_rdf.heads.motion import (
    MotionConfig,
    RowPredictor,
    compute_plan_waypoints,
    compute_row_futures,
)
from gmark_rdf.heads.objects import ASKER_BODY_M, ObjectTable
from gmark_rdf.kg.geometry import compute_polyline_distance
from gmark_rdf.qa import text as T
from gmark_rdf.scene.model import FloatArray

WAYPOINT_STEPS = (4, 9, 14, 19, 24, 29)  # indices into 0.1 s futures of the 0.5 s waypoints
_EXTEND_M = 200.0


@dataclass(frozen=True, slots=True, kw_only=True)
class GapConfig:
    gap_m: float = 6.0
    corridor_half_width_m: float = 2.0
    min_confidence: float = 0.3

    def __post_init__(self) -> None:
        if not (self.gap_m > 0 and self.corridor_half_width_m > 0):
            raise ValueError("gap_m and corridor_half_width_m must be > 0 metres")
        if not 0 <= self.min_confidence <= 1:
            raise ValueError("min_confidence must be in [0, 1]")


def _arc(poly: FloatArray) -> FloatArray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(poly, axis=0), axis=1))])


def _project(
    points: FloatArray, poly: FloatArray, arc: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """(distance, arc length) of points on a polyline."""
    d, along = compute_polyline_distance(points, poly)
    seg = np.minimum(np.floor(along).astype(int), len(poly) - 2)
    frac = along - seg
    return d, arc[seg] + frac * (arc[seg + 1] - arc[seg])


def compute_gap_plan(
    start_xy: FloatArray,
    plan_xy: FloatArray,
    obstacles_now: FloatArray,
    obstacles_at_waypoints: FloatArray,
    cfg: GapConfig | None = None,
) -> tuple[FloatArray, bool]:
    """(K, 2) plan with gap keeping and whether it changed.

    ``plan_xy`` (K, 2) waypoints; ``obstacles_now`` (J, 2) current positions;
    ``obstacles_at_waypoints`` (J, K, 2) predicted positions at the waypoint times.
    """
    cfg = cfg or GapConfig()
    plan = np.asarray(plan_xy, dtype=np.float64)
    k_n = len(plan)
    if k_n == 0 or len(obstacles_now) == 0:
        return plan, False
    poly = np.vstack([start_xy, plan])
    arc = _arc(poly)
    if arc[-1] <= 1e-6:
        return plan, False  # standing still: nothing to hold back
    last = poly[-1] - poly[-2] if np.linalg.norm(poly[-1] - poly[-2]) > 1e-6 else poly[-1] - poly[0]
    ext = np.vstack([poly, poly[-1] + _EXTEND_M * last / np.linalg.norm(last)])
    ext_arc = _arc(ext)
    d0, s0 = _project(np.asarray(obstacles_now, np.float64), ext, ext_arc)
    ahead = (s0 > 0) & (d0 < cfg.corridor_half_width_m)
    if not ahead.any():
        return plan, False
    s_plan = arc[1:]
    # every ahead obstacle's waypoint positions projected at once (each point's own projection)
    at = np.asarray(obstacles_at_waypoints, np.float64)[ahead]
    d, s = (v.reshape(len(at), -1) for v in _project(at.reshape(-1, 2), ext, ext_arc))
    cap = np.where(d < cfg.corridor_half_width_m, np.maximum(0.0, s - cfg.gap_m), np.inf)
    s_new = np.minimum.accumulate(np.minimum(s_plan, cap.min(axis=0))[::-1])[::-1]
    if np.allclose(s_new, s_plan):
        return plan, False
    xy = np.stack([np.interp(s_new, arc, poly[:, 0]), np.interp(s_new, arc, poly[:, 1])], axis=1)
    return xy, True


def compute_table_obstacles(
    table: ObjectTable,
    motion: MotionConfig,
    min_confidence: float,
    predictor: RowPredictor | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Current positions (J, 2) and positions at the six waypoint times (J, 6, 2) of the rows
    that may be obstacles (confident enough, not the asker's own body)."""
    keep = (table.confidence >= min_confidence) & (
        np.linalg.norm(table.xy - table.asker.xy, axis=1) >= ASKER_BODY_M
    )
    rows = np.flatnonzero(keep).tolist()
    if predictor is None:
        futures = compute_row_futures(table, rows, motion)
        return table.xy[keep], futures[:, list(WAYPOINT_STEPS)]
    now = table.xy[rows].reshape(-1, 2)
    end = np.array([f for f, _ in predictor(table, rows)], dtype=np.float64).reshape(-1, 2)
    frac = (np.arange(1, 7) / 6.0)[None, :, None]
    return now, now[:, None] + frac * (end - now)[:, None]


@dataclass(frozen=True, slots=True, kw_only=True)
class TrajectoryInputs:
    """What the NQ9 rule computes: the plan, its gap-kept version, the predicted obstacles."""

    start: FloatArray  # (2,) the asker's location
    plan: FloatArray  # (6, 2) waypoints 0.5 s apart, ego frame
    held: FloatArray  # (6, 2) the gap-kept plan (the rule's answer)
    held_back: bool
    obstacles: FloatArray  # (J, 6, 2) predicted positions at the waypoint times


def compute_trajectory_inputs(
    table: ObjectTable,
    cfg: GapConfig | None = None,
    motion: MotionConfig | None = None,
    predictor: RowPredictor | None = None,
) -> TrajectoryInputs:
    """The NQ9 rule's plan (the asker's shared plan at 0.5 … 3 s, the last waypoint held; a
    plan of another step is resampled) and its gap-kept version; ``predictor`` predicts the
    obstacles' 3 s positions (default: the kinematic rule), positions at the waypoint times
    linear from the current one."""
    cfg = cfg or GapConfig()
    motion = motion or MotionConfig()
    plan = compute_plan_waypoints(table.asker)
    now, at_wp = compute_table_obstacles(table, motion, cfg.min_confidence, predictor)
    held, held_back = compute_gap_plan(table.asker.xy, plan, now, at_wp, cfg)
    return TrajectoryInputs(
        start=table.asker.xy, plan=plan, held=held, held_back=held_back, obstacles=at_wp
    )


#: Whether to hold the plan back when the rule would (a learned head).
HoldDecider = Callable[[TrajectoryInputs], bool]


def answer_nq9(
    table: ObjectTable,
    cfg: GapConfig | None = None,
    motion: MotionConfig | None = None,
    decide: HoldDecider | None = None,
    predictor: RowPredictor | None = None,
) -> str:
    """The gap-kept plan; ``decide`` may keep the plan itself where the rule holds it back."""
    inputs = compute_trajectory_inputs(table, cfg, motion, predictor)
    keep_plan = inputs.held_back and decide is not None and not decide(inputs)
    return T.answer_nq9(np.asarray(inputs.plan if keep_plan else inputs.held).tolist())
