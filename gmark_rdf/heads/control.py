"""NQ8 head: suggested speed and steering classes from the asker's plan, held back for objects
ahead on its path.

1. The plan is the six waypoints the question's context phrase states (``… if my planned
   future trajectory is TE6?``), starting at the asker location of the question prefix; without
   one, the asker's plan in the scene.
2. Obstacles are the objects of the context (the *predicted* NQ7 answer): each moves on a
   straight line from its location to its predicted 3 s position (constant velocity).
3. ``gmark_rdf.heads.trajectory.compute_gap_plan`` holds the plan back behind any of them that
   would come within the gap on the path.
4. The (adjusted) plan is turned into the asker's own frame with its heading (from the scene:
   the CAV's reported pose) and classified by the official speed/steering classifier
   (``gmark_rdf.qa.classes.compute_speed_steering``, which reads only the six 0.5 s
   waypoints).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from gmark_rdf.heads.motion import answer_part, context_of
from gmark_rdf.heads.objects import ASKER_BODY_M, ObjectTable
from gmark_rdf.heads.trajectory import WAYPOINT_STEPS, GapConfig, compute_gap_plan
from gmark_rdf.qa import text as T
from gmark_rdf.qa.classes import compute_speed_steering
from gmark_rdf.scene.model import FloatArray

_TE6_RE = re.compile(r"my planned future trajectory (?:is )?(\[[^\]]*\])")
_PREFIX_RE = re.compile(r"^I am (CAV_EGO|CAV_1) at \(([-\d.eE+]+),([-\d.eE+]+)\)\.")


def parse_asker_location(question: str) -> tuple[float, float] | None:
    m = _PREFIX_RE.match(question)
    return (float(m.group(2)), float(m.group(3))) if m else None


def find_plan_text(question: str) -> str | None:
    """The ``[(x,y),…]`` text of the asker's plan the question states (body or context
    phrase: ``… my planned future trajectory [is] TE6``), if any."""
    m = _TE6_RE.search(question)
    return m.group(1) if m else None


def parse_asker_plan(question: str) -> FloatArray | None:
    """(6, 2) the asker's planned waypoints the question states, if it states them (read-only:
    the nine questions of a (frame, asker) state the same plan, which is parsed once)."""
    text = find_plan_text(question)
    return None if text is None else _parse_plan(text)


@lru_cache(maxsize=64)
def _parse_plan(text: str) -> FloatArray | None:
    plan, ok = T.parse_trajectory(text, 6)
    plan.setflags(write=False)
    return plan if ok else None


def compute_own_frame(points: FloatArray, origin: FloatArray, yaw_rad: float) -> FloatArray:
    """Points in the frame of a vehicle at ``origin`` heading ``yaw_rad`` (ego-frame inputs)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    rel = np.asarray(points, np.float64) - origin
    return np.stack([rel[:, 0] * c + rel[:, 1] * s, -rel[:, 0] * s + rel[:, 1] * c], axis=1)


def compute_speed_steering_of_plan(
    start_xy: FloatArray, plan6: FloatArray, yaw_rad: float
) -> tuple[int, int]:
    """Official classes of a 6-waypoint plan (0.5 s apart) started at ``start_xy``."""
    own = compute_own_frame(plan6, start_xy, yaw_rad)
    traj30 = np.zeros((30, 2))
    traj30[list(WAYPOINT_STEPS)] = own
    ss = compute_speed_steering(np.zeros(2), traj30)
    return ss.speed_idx, ss.steering_idx


def context_obstacles(question: str) -> tuple[FloatArray, FloatArray]:
    """(J, 2) locations and (J, 6, 2) positions at 0.5 … 3 s of the context's moving objects."""
    objs = T.parse_answer_objects(answer_part(context_of(question)), with_future=True)
    if not objs:
        return np.empty((0, 2)), np.empty((0, 6, 2))
    loc = np.array([o.location for o in objs], dtype=np.float64)
    fut = np.array([o.future for o in objs], dtype=np.float64)
    f = (np.arange(1, 7) / 6.0)[None, :, None]
    return loc, loc[:, None] + f * (fut - loc)[:, None]


@dataclass(frozen=True, slots=True, kw_only=True)
class ControlInputs:
    """What the NQ8 rule computes before it picks the classes."""

    own_plan: FloatArray  # (6, 2) the plan in the asker's own frame
    rule: tuple[int, int]  # official classes of the plan
    held: tuple[int, int]  # official classes of the gap-kept plan (the rule's answer)
    held_back: bool
    plan: FloatArray  # (6, 2) ego frame
    obstacles: FloatArray  # (J, 6, 2) the context's objects at the waypoint times


def compute_control_inputs(
    table: ObjectTable, question: str, cfg: GapConfig | None = None
) -> ControlInputs | None:
    """The NQ8 rule's inputs and both classifications; None without a 6-waypoint plan."""
    cfg = cfg or GapConfig()
    loc = parse_asker_location(question)
    start = np.asarray(loc, np.float64) if loc is not None else table.asker.xy
    plan = parse_asker_plan(question)
    if plan is None:
        plan = table.asker.plan_xy
    if len(plan) < 6:
        return None
    now, at_wp = context_obstacles(question)
    mine = np.linalg.norm(now - start, axis=1) >= ASKER_BODY_M if len(now) else np.ones(0, bool)
    adjusted, held_back = compute_gap_plan(start, plan[:6], now[mine], at_wp[mine], cfg)
    yaw = table.asker.yaw_rad
    return ControlInputs(
        own_plan=compute_own_frame(plan[:6], start, yaw),
        rule=compute_speed_steering_of_plan(start, plan[:6], yaw),
        held=compute_speed_steering_of_plan(start, adjusted, yaw),
        held_back=held_back,
        plan=plan[:6],
        obstacles=at_wp[mine],
    )


#: Picks the classes from what the rule computed (a learned head).
ControlDecider = Callable[[ControlInputs], tuple[int, int]]


def answer_nq8(
    table: ObjectTable,
    question: str,
    cfg: GapConfig | None = None,
    decide: ControlDecider | None = None,
) -> str:
    inputs = compute_control_inputs(table, question, cfg)
    if inputs is None:
        return T.answer_nq8(4, 2)
    return T.answer_nq8(*(inputs.held if decide is None else decide(inputs)))
