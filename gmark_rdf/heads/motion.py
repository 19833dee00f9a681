"""NQ5 / NQ7 heads: where the notable objects go in the next 3 s, by transparent kinematics.

Per object row of an :class:`~gmark_rdf.heads.objects.ObjectTable`:

* velocity v: the reported (fused) velocity, else a straight-line fit of the track history
  (t, x, y) and the current position, else zero;
* |v| below ``stationary_speed_mps`` is read as standing still (detector velocity noise);
* ``model="cv"`` (default): constant velocity, x(t) = x0 + v t;
  ``model="ctrv"``: constant turn rate and speed, with the yaw rate ω from the heading change
  between the older and the newer half of the track history; |ω| below ``min_yaw_rate_rad_s``
  or fewer than ``min_turn_points`` history points fall back to constant velocity; ω is
  clipped to ``max_yaw_rate_rad_s``. With 0.5 s of history and decimetre position noise, ω is
  uncertain by ~0.2 rad/s, which over 3 s moves a 20 m/s car by metres sideways, so ``cv`` is
  the default;
* an object that is another CAV (within ``cav_match_m`` of its shared location) follows that
  CAV's planned trajectory instead — V2V messages carry plans, and the benchmark's reference
  future of that object *is* the CAV's plan.

The action is the official classifier (``gmark_rdf.qa.classes.compute_action``) run on the
predicted 30-step future, so "staying", "moving forward" and "turning" mean what the labels mean.

NQ5 answers for the objects its context (the *predicted* NQ4 answer) lists, each matched to the
nearest row within ``row_match_m``; an unmatched location is reported as staying in place. NQ7
does the same for the NQ5 part of its context, and where the NQ6 part says the other CAV is a
notable object, the object at that CAV's location takes the CAV's location and planned future.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Collection
from dataclasses import dataclass
from typing import Literal

import numpy as np

from gmark_rdf.heads.objects import CavState, ObjectTable
from gmark_rdf.qa import text as T
from gmark_rdf.qa.classes import compute_action
from gmark_rdf.scene.model import FloatArray

HORIZON_STEPS = 30
STEP_S = 0.1


@dataclass(frozen=True, slots=True, kw_only=True)
class MotionConfig:
    model: Literal["cv", "ctrv"] = "cv"
    stationary_speed_mps: float = 1.0
    min_yaw_rate_rad_s: float = 0.1
    max_yaw_rate_rad_s: float = 0.6
    min_turn_points: int = 3
    cav_match_m: float = 2.0  # an object this close to another CAV's location is that CAV
    row_match_m: float = 2.0  # a context location is the nearest row within this

    def __post_init__(self) -> None:
        if self.model not in ("cv", "ctrv"):
            raise ValueError(f"model must be 'cv' or 'ctrv', got {self.model!r}")
        if self.stationary_speed_mps < 0 or self.max_yaw_rate_rad_s < 0:
            raise ValueError("stationary_speed_mps and max_yaw_rate_rad_s must be >= 0")
        if self.min_turn_points < 2:
            raise ValueError("min_turn_points must be >= 2")
        if not (self.cav_match_m > 0 and self.row_match_m > 0):
            raise ValueError("cav_match_m and row_match_m must be > 0 metres")


def compute_velocity(
    xy: FloatArray, velocity_mps: FloatArray, history: FloatArray, t_s: float
) -> FloatArray:
    """(2,) velocity: reported, else fitted on history + the current point, else zero."""
    if np.all(np.isfinite(velocity_mps)):
        return np.asarray(velocity_mps, dtype=np.float64)
    if len(history):
        pts = np.vstack([history[-5:], [[t_s, xy[0], xy[1]]]])
        t = pts[:, 0] - t_s
        if np.ptp(t) > 0:
            return np.asarray(np.polyfit(t, pts[:, 1:], 1)[0], dtype=np.float64)
    return np.zeros(2)


def compute_yaw_rate(history: FloatArray, xy: FloatArray, t_s: float, min_points: int) -> float:
    """Turn rate (rad/s) from the track: the heading change between the displacement over the
    older half and over the newer half of the history (long baselines keep position noise
    small against the displacement); 0 with fewer than ``min_points`` history points or when
    the object barely moves."""
    if len(history) < min_points:
        return 0.0
    pts = np.vstack([history, [[t_s, xy[0], xy[1]]]])
    mid = len(pts) // 2
    d_old = pts[mid, 1:] - pts[0, 1:]
    d_new = pts[-1, 1:] - pts[mid, 1:]
    if min(np.hypot(*d_old), np.hypot(*d_new)) < 1.0:
        return 0.0
    turn = math.atan2(d_new[1], d_new[0]) - math.atan2(d_old[1], d_old[0])
    turn = (turn + math.pi) % (2 * math.pi) - math.pi
    dt = ((pts[-1, 0] + pts[mid, 0]) - (pts[mid, 0] + pts[0, 0])) / 2
    return turn / dt if dt > 0 else 0.0


def compute_future_xy(
    xy: FloatArray, velocity_mps: FloatArray, yaw_rate_rad_s: float, cfg: MotionConfig
) -> FloatArray:
    """(30, 2) positions at 0.1, 0.2, …, 3.0 s under constant velocity or turn rate."""
    t = STEP_S * np.arange(1, HORIZON_STEPS + 1)
    v = np.asarray(velocity_mps, dtype=np.float64)
    speed = float(np.hypot(*v))
    if speed < cfg.stationary_speed_mps:
        return np.repeat(np.asarray(xy, np.float64)[None], HORIZON_STEPS, axis=0)
    w = float(np.clip(yaw_rate_rad_s, -cfg.max_yaw_rate_rad_s, cfg.max_yaw_rate_rad_s))
    if cfg.model == "cv" or abs(w) < cfg.min_yaw_rate_rad_s:
        return np.asarray(xy, np.float64)[None] + t[:, None] * v[None]
    th = math.atan2(v[1], v[0])
    dx = speed / w * (np.sin(th + w * t) - math.sin(th))
    dy = -speed / w * (np.cos(th + w * t) - math.cos(th))
    return np.stack([xy[0] + dx, xy[1] + dy], axis=1)


def compute_plan_future(cav: CavState) -> FloatArray:
    """(30, 2) a CAV's plan at 0.1 s steps (linear between its location and waypoints)."""
    if len(cav.plan_xy) == 0:
        return np.repeat(cav.xy[None], HORIZON_STEPS, axis=0)
    times = cav.plan_dt_s * np.arange(0, len(cav.plan_xy) + 1)
    pts = np.vstack([cav.xy, cav.plan_xy])
    t = STEP_S * np.arange(1, HORIZON_STEPS + 1)
    return np.stack([np.interp(t, times, pts[:, 0]), np.interp(t, times, pts[:, 1])], axis=1)


PLAN_STEP_S = 0.5  # the questions' and NQ9's waypoint step (TE6: 0.5, 1.0, …, 3.0 s)


def compute_plan_waypoints(cav: CavState, n: int = 6, step_s: float = PLAN_STEP_S) -> FloatArray:
    """(n, 2) a CAV's plan at ``step_s``, 2·``step_s``, … (TE6 by default): linear between its
    location and its waypoints (every ``plan_dt_s``), the last waypoint held; its location
    without a plan. A plan already at ``step_s`` is returned as it is (its first n points)."""
    times = cav.plan_dt_s * np.arange(len(cav.plan_xy) + 1)
    pts = np.vstack([cav.xy, np.asarray(cav.plan_xy, np.float64).reshape(-1, 2)])
    t = step_s * np.arange(1, n + 1)
    return np.stack([np.interp(t, times, pts[:, 0]), np.interp(t, times, pts[:, 1])], axis=1)


def nearest_row(table: ObjectTable, xy: FloatArray, radius_m: float) -> int | None:
    """The row nearest ``xy`` if it lies within ``radius_m`` (how an answer's location is
    matched back to the object it names)."""
    if not len(table):
        return None
    d = np.linalg.norm(table.xy - np.asarray(xy, np.float64), axis=1)
    k = int(np.argmin(d))
    return k if d[k] < radius_m else None


def matching_cav(table: ObjectTable, xy: FloatArray, radius_m: float) -> CavState | None:
    """The other CAV whose location lies within ``radius_m`` of ``xy`` (nearest), if any."""
    best, best_d = None, radius_m
    for cav in table.others:
        d = float(np.hypot(*(cav.xy - xy)))
        if d < best_d:
            best, best_d = cav, d
    return best


def compute_row_future(table: ObjectTable, k: int, cfg: MotionConfig) -> FloatArray:
    """(30, 2) predicted future of row ``k`` (a CAV's plan when the row is that CAV)."""
    out: FloatArray = compute_row_futures(table, [k], cfg)[0]
    return out


def compute_row_futures(table: ObjectTable, rows: list[int], cfg: MotionConfig) -> FloatArray:
    """(len(rows), 30, 2) predicted futures of ``rows``, each row's its own: another CAV's plan
    when the row is that CAV, else its velocity (``compute_velocity``) and, with ``ctrv``, its
    turn rate (``compute_future_xy``). The constant-velocity rows are moved all at once (the
    same float operations, element by element, as ``compute_future_xy``)."""
    n = len(rows)
    xy = table.xy[rows].reshape(n, 2)
    out = np.empty((n, HORIZON_STEPS, 2))
    cavs = _matching_cavs(table, xy, cfg.cav_match_m)
    for i, cav in cavs.items():
        out[i] = compute_plan_future(cav)
    own = [i for i in range(n) if i not in cavs]
    if cfg.model != "cv":
        for i in own:
            k = rows[i]
            v = compute_velocity(xy[i], table.velocity_mps[k], table.history[k], table.t_s)
            w = compute_yaw_rate(table.history[k], xy[i], table.t_s, cfg.min_turn_points)
            out[i] = compute_future_xy(xy[i], v, w, cfg)
        return out
    vel = table.velocity_mps[[rows[i] for i in own]].reshape(-1, 2)
    for j in np.flatnonzero(~np.isfinite(vel).all(axis=1)):
        i = own[j]
        vel[j] = compute_velocity(xy[i], vel[j], table.history[rows[i]], table.t_s)
    t = STEP_S * np.arange(1, HORIZON_STEPS + 1)
    at = xy[own]
    moved = at[:, None, :] + t[None, :, None] * vel[:, None, :]
    still = np.hypot(vel[:, 0], vel[:, 1]) < cfg.stationary_speed_mps
    moved[still] = at[still, None, :]
    out[own] = moved
    return out


def _matching_cavs(table: ObjectTable, xy: FloatArray, radius_m: float) -> dict[int, CavState]:
    """{i: the other CAV at point ``xy[i]``} (``matching_cav`` of each point)."""
    best = np.full(len(xy), -1)
    best_d = np.full(len(xy), radius_m)
    for j, cav in enumerate(table.others):
        d = np.hypot(cav.xy[0] - xy[:, 0], cav.xy[1] - xy[:, 1])
        closer = d < best_d
        best[closer] = j
        best_d[closer] = d[closer]
    return {int(i): table.others[best[i]] for i in np.flatnonzero(best >= 0)}


def compute_table_futures(table: ObjectTable, cfg: MotionConfig | None = None) -> FloatArray:
    """(N, 30, 2) predicted futures of every row."""
    return compute_row_futures(table, list(range(len(table))), cfg or MotionConfig())


#: Predicts (3 s position, action) of table rows: the kinematic rule below, or a learned model
#: (``heads.learned.motion``) wrapped to this signature.
RowPredictor = Callable[[ObjectTable, list[int]], list[tuple[tuple[float, float], int]]]


def rule_predictor(cfg: MotionConfig) -> RowPredictor:
    """Constant velocity (or turn rate) from the row's motion cues; the official action
    classifier on that predicted future."""

    def predict(table: ObjectTable, rows: list[int]) -> list[tuple[tuple[float, float], int]]:
        futures = compute_row_futures(table, rows, cfg)
        return [
            (_p(fut[-1]), compute_action(table.xy[k], fut))
            for k, fut in zip(rows, futures, strict=True)
        ]

    return predict


def predict_objects(
    table: ObjectTable,
    locations: list[tuple[float, float]],
    cfg: MotionConfig,
    predictor: RowPredictor | None = None,
) -> list[T.MovingObject]:
    """Location, action and 3 s position of the objects reported at ``locations``: another CAV
    follows its plan; a location matching a row (nearest within ``row_match_m``) is predicted
    by ``predictor`` (default: the rule); an unmatched one is reported staying in place."""
    predictor = predictor or rule_predictor(cfg)
    out: list[T.MovingObject | None] = []
    pending: list[tuple[int, int]] = []  # (answer index, row)
    for i, location in enumerate(locations):
        xy = np.asarray(location, dtype=np.float64)
        cav = matching_cav(table, xy, cfg.cav_match_m)
        if cav is not None:
            fut = compute_plan_future(cav)
            loc = (float(cav.xy[0]), float(cav.xy[1]))
            out.append(T.MovingObject(location=loc, action=compute_action(cav.xy, fut),
                                      future=_p(fut[-1])))
            continue
        k = nearest_row(table, xy, cfg.row_match_m)
        if k is not None:
            out.append(None)
            pending.append((i, k))
            continue
        out.append(T.MovingObject(location=location, action=3, future=location))
    if pending:
        for (i, _), (future, action) in zip(
            pending, predictor(table, [k for _, k in pending]), strict=True
        ):
            out[i] = T.MovingObject(location=locations[i], action=action, future=future)
    return [o for o in out if o is not None]


def _p(v: FloatArray) -> tuple[float, float]:
    return (float(v[0]), float(v[1]))


def context_of(question: str) -> str:
    """The question's context (after ``Context: ``), or the empty string."""
    return question.split(T.CONTEXT_MARKER, 1)[1] if T.CONTEXT_MARKER in question else ""


def answer_part(context: str) -> str:
    """The parent answer inside a context: from its first ``There is`` on (the parent phrase
    before it may hold points, e.g. the asker's plan, which the official parser would read)."""
    i = context.find("There is")
    return context[i:] if i >= 0 else ""


def answer_nq5(
    table: ObjectTable,
    question: str,
    cfg: MotionConfig | None = None,
    predictor: RowPredictor | None = None,
    doubtful: Collection[int] = (),
) -> str:
    """NQ5 answer for the objects the question's context (predicted NQ4) lists, less the asker's
    own body and those whose row (nearest within ``row_match_m``; never another CAV) is in
    ``doubtful``.

    The asker's own body (within ``cav_match_m`` of its location) is an object of the official
    NQ4 labels when the other CAV annotated it, but NQ5 does not name it: the official L2 pairs
    every named object with a reference one however far, and the labels have the body only in
    some of the frames where another CAV detects it. Measured: rule heads, realistic
    detections, real dev sample, NQ5 L2 5.91 -> 5.58 m; on a simulated val split (learned
    heads) an own body named in NQ5 was 0 m off when the labels had it (67 of 112) and 56 m on
    average when they did not. Its future is the asker's plan, which the asker knows."""
    cfg = cfg or MotionConfig()
    ctx = answer_part(context_of(question))
    locs = [
        o.location
        for o in T.parse_answer_objects(ctx, with_future=False)
        if math.hypot(o.location[0] - table.asker.xy[0], o.location[1] - table.asker.xy[1])
        >= cfg.cav_match_m
    ]
    if doubtful:
        locs = [
            xy
            for xy in locs
            if matching_cav(table, np.asarray(xy, dtype=np.float64), cfg.cav_match_m) is not None
            or nearest_row(table, np.asarray(xy, dtype=np.float64), cfg.row_match_m)
            not in doubtful
        ]
    return T.answer_nq5(predict_objects(table, locs, cfg, predictor))


_NQ6_RE = re.compile(
    r"(CAV_EGO|CAV_1) is at \(([-\d.eE+]+),([-\d.eE+]+)\).*?"
    r"Its planned future trajectory is \[\(([-\d.eE+]+),([-\d.eE+]+)\)\]"
)


def parse_nq6_sentence(text: str) -> tuple[tuple[float, float], tuple[float, float], bool] | None:
    """(location, planned 3 s position, is notable) from an NQ6 answer text, if it parses."""
    m = _NQ6_RE.search(text)
    if m is None:
        return None
    loc = (float(m.group(2)), float(m.group(3)))
    fut = (float(m.group(4)), float(m.group(5)))
    return loc, fut, "is a notable object" in text


def answer_nq7(
    table: ObjectTable,
    question: str,
    cfg: MotionConfig | None = None,
    predictor: RowPredictor | None = None,
) -> str:
    """NQ7: the NQ5 part of the context re-predicted, the other CAV's plan where NQ6 says it is
    notable."""
    cfg = cfg or MotionConfig()
    ctx = context_of(question)
    cut = ctx.find("CAV_")
    nq5_part, nq6_part = (ctx[:cut], ctx[cut:]) if cut >= 0 else (ctx, "")
    locs = [o.location for o in T.parse_answer_objects(answer_part(nq5_part), with_future=False)]
    objects = predict_objects(table, locs, cfg, predictor)
    cav = parse_nq6_sentence(nq6_part)
    if cav is not None and cav[2]:
        (cx, cy), fut, _ = cav
        for i, o in enumerate(objects):
            if math.hypot(o.location[0] - cx, o.location[1] - cy) < cfg.cav_match_m:
                action = compute_action(np.array([cx, cy]), _line30((cx, cy), fut))
                objects[i] = T.MovingObject(location=(cx, cy), action=action, future=fut)
    return T.answer_nq7(objects)


def _line30(start: tuple[float, float], end: tuple[float, float]) -> FloatArray:
    f = np.arange(1, HORIZON_STEPS + 1)[:, None] / HORIZON_STEPS
    a, b = np.asarray(start, np.float64), np.asarray(end, np.float64)
    out: FloatArray = a[None] + f * (b - a)[None]
    return out
