"""What-if edits of a parsed scene: answer for a position or planned trajectory other than the
one an agent reported (a question's stated plan, a candidate manoeuvre)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from gmark_rdf.errors import InputError, Problem
from gmark_rdf.scene.model import Scene
from gmark_rdf.scene.schema import MAX_RANGE_FROM_EGO_M


def with_agent_state(
    scene: Scene,
    agent_id: str,
    *,
    xy: tuple[float, float] | None = None,
    plan: Sequence[Sequence[float]] | None = None,
    plan_dt_s: float | None = None,
) -> Scene:
    """``scene`` with agent ``agent_id`` at ``xy`` and/or following ``plan`` (ego frame, metres;
    waypoint k at (k + 1) · ``plan_dt_s`` seconds, default the agent's own step)."""
    ids = [a.agent_id for a in scene.agents]
    if agent_id not in ids:
        raise InputError(
            f"no agent {agent_id!r} in scene {scene.scene_id!r}",
            [Problem(pointer="/asker", found=repr(agent_id), expected="one of " + ", ".join(ids))],
        )
    points: list[list[float]] = []
    for k, p in enumerate(plan or []):
        try:
            ok = (
                isinstance(p, Sequence)
                and not isinstance(p, str)
                and len(p) == 2
                and all(
                    isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                    for v in p
                )
            )
        except OverflowError:  # an int beyond a double's range
            ok = False
        if not ok:
            raise InputError(
                "the planned trajectory is not a list of [x, y] points",
                [
                    Problem(
                        pointer=f"/trajectory/{k}",
                        found=repr(p)[:80],
                        expected="[x_m, y_m], finite numbers",
                    )
                ],
            )
        if math.hypot(p[0], p[1]) > MAX_RANGE_FROM_EGO_M:
            raise InputError(
                "a waypoint is too far from the ego",
                [
                    Problem(
                        pointer=f"/trajectory/{k}",
                        found=repr(p),
                        expected=f"within {MAX_RANGE_FROM_EGO_M:.0f} m of the ego",
                    )
                ],
            )
        points.append([float(p[0]), float(p[1])])
    if plan_dt_s is not None and not plan_dt_s > 0:
        raise InputError(
            "the waypoint step must be positive",
            [
                Problem(
                    pointer="/trajectory_dt_s",
                    found=repr(plan_dt_s),
                    expected="a number > 0 (seconds)",
                )
            ],
        )
    agents = []
    for agent in scene.current.agents:
        if agent.agent_id == agent_id:
            if xy is not None:
                pose = dataclasses.replace(agent.pose, x_m=float(xy[0]), y_m=float(xy[1]))
                agent = dataclasses.replace(agent, pose=pose)
            if plan is not None:
                agent = dataclasses.replace(
                    agent,
                    planned_trajectory=np.asarray(points, np.float64).reshape(-1, 2),
                    trajectory_dt_s=plan_dt_s or agent.trajectory_dt_s,
                )
        agents.append(agent)
    current = dataclasses.replace(scene.current, agents=tuple(agents))
    return dataclasses.replace(scene, current=current)


def without_observations(scene: Scene, obs_ids: set[str] | frozenset[str]) -> Scene:
    """``scene`` whose current frame lacks the observations ``obs_ids`` (the history is kept)."""
    agents = tuple(
        dataclasses.replace(
            a, observations=tuple(o for o in a.observations if o.obs_id not in obs_ids)
        )
        for a in scene.current.agents
    )
    return dataclasses.replace(scene, current=dataclasses.replace(scene.current, agents=agents))
