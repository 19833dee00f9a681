"""Latency compensation: bring each agent's message forward to the frame's time.

A partner's message is often older than the frame it joins (V2V latency). When an agent's
``timestamp_s`` is older than the frame's, by ``age`` seconds, the receiver moves (constant
velocity, in the ego frame, after the coordinate mapping):

* each observation by its reported velocity × age (observations without one stay put);
* the agent's pose by its own velocity × age (unchanged without one);
* its planned trajectory onto the frame's time grid: waypoint k is re-sampled at
  ``(k + 1) · dt`` after the frame time along the plan (the message-time position first),
  extrapolating the last segment past its end.

Only the message time stamp is used; nothing of the ground truth.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from gmark_rdf.scene.model import Agent, FloatArray, Observation, Pose2D, observer_range


def compensate_latency(agent: Agent, frame_t_s: float) -> Agent:
    """``agent`` as of ``frame_t_s`` (its ``latency_s`` records the age compensated)."""
    age = frame_t_s - agent.timestamp_s
    if age <= 0.0:
        return agent
    pose = agent.pose
    moved_pose = pose
    if agent.velocity_mps is not None:
        vx, vy = agent.velocity_mps
        moved_pose = Pose2D(x_m=pose.x_m + vx * age, y_m=pose.y_m + vy * age, yaw_rad=pose.yaw_rad)
    observations = tuple(_move(o, age, moved_pose) for o in agent.observations)
    plan = _resample_plan(pose, agent.planned_trajectory, agent.trajectory_dt_s, age)
    return dataclasses.replace(
        agent,
        pose=moved_pose,
        observations=observations,
        planned_trajectory=plan,
        timestamp_s=frame_t_s,
        latency_s=age,
    )


def _move(o: Observation, age: float, pose: Pose2D) -> Observation:
    """``o`` brought forward; its range from the agent's brought-forward ``pose``."""
    x, y = o.x_m, o.y_m
    if o.velocity_mps is not None:
        x, y = x + o.velocity_mps[0] * age, y + o.velocity_mps[1] * age
    return dataclasses.replace(o, x_m=x, y_m=y, range_m=observer_range(x, y, pose))


def _resample_plan(pose: Pose2D, plan: FloatArray, dt: float, age: float) -> FloatArray:
    if len(plan) == 0:
        return plan
    pts = np.vstack([[pose.x_m, pose.y_m], plan])
    times = dt * np.arange(len(pts)) - age  # relative to the frame time
    want = dt * np.arange(1, len(plan) + 1)
    slope = (pts[-1] - pts[-2]) / dt  # extrapolate the last segment
    pts = np.vstack([pts, pts[-1] + slope * (want[-1] - times[-1] + dt)])
    times = np.append(times, want[-1] + dt)
    out: FloatArray = np.column_stack(
        [np.interp(want, times, pts[:, 0]), np.interp(want, times, pts[:, 1])]
    )
    return out
