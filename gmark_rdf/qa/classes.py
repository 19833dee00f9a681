"""The official V2V-GoT-QA classifiers (BENCHMARK.md §4), shared by the generator and the heads.

    compute_speed_steering(start, traj30)      SpeedSteering (official speed/steering classes)
    compute_action(current, future30)          action index into ``qa.text.ACTION_CLASSES``

Positions are BEV (x, y) in metres; a 30-step trajectory is 3 s at 10 Hz. The official steering
rule calls negative angles "left" (y > 0 is to the right).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True, kw_only=True)
class SpeedSteering:
    speed_idx: int
    steering_idx: int
    dist: float
    angle_deg: float


def compute_speed_steering(start: np.ndarray, traj30: np.ndarray) -> SpeedSteering:
    """Official classifier: W = traj at 4, 9, …, 29; m = (W5 − start)/6; thresholds of §4."""
    t = np.asarray(traj30, dtype=np.float64)
    w = t[[4, 9, 14, 19, 24, 29]]
    diffs = np.diff(np.concatenate([np.asarray(start, np.float64)[None], w]), axis=0)
    m = diffs.mean(axis=0)
    dist = float(np.linalg.norm(m))
    angle = float(np.arctan2(m[1], m[0]) * (180.0 / np.pi))
    if dist > 8:
        speed = 0
    elif dist > 4:
        speed = 1
    elif dist > 2:
        speed = 2
    elif dist > 0.1:
        speed = 3
    else:
        speed = 4
    if dist < 0.5 or -5 <= angle <= 5:
        steer = 2
    elif angle <= -15:
        steer = 0
    elif -15 < angle < -5:
        steer = 1
    elif 5 < angle < 15:
        steer = 3
    elif angle >= 15:
        steer = 4
    else:  # NaN angle
        steer = 2
    return SpeedSteering(speed_idx=speed, steering_idx=steer, dist=dist, angle_deg=angle)


def compute_action(current: np.ndarray, future30: np.ndarray) -> int:
    """0 moving forward, 1 turning left, 2 turning right, 3 staying at the same location."""
    cur = np.asarray(current, dtype=np.float64)
    fut = np.asarray(future30, dtype=np.float64)
    if compute_speed_steering(cur, fut).speed_idx == 4:
        return 3
    vel = np.diff(np.concatenate([cur[None], fut]), axis=0)
    steer = compute_speed_steering(vel[0], vel).steering_idx
    if steer in (0, 1):
        return 1
    if steer in (3, 4):
        return 2
    return 0
