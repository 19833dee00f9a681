"""Small kits with poses, built in code, for the bench tests (no data files).

World frame: x east, y to the right (the kit's LiDAR axes, all yaws 0 unless stated).
``scenario_kit`` (scene 0, frames 0..31, frame 31 without poses; scene 1 with 5 frames):
  CAV_EGO  world (t, 0)               -> 1 m per frame (moderate, straight)
  CAV_1    world (25 + 0.5 t, 3)      -> loc (25, 3) at t = 0 (slow, straight)
  id 1     CAV_1's body, world (25.6 + 0.5 t, 3.3): 0.67 m from CAV_1 (other-CAV substitution)
  id 2     static car world (12, 2.4)       visible to ego and cav1
  id 3     static car world (20, -1.5)      visible to cav1 only
  id 4     car world (45 + 2 t, 3.5)        visible to cav1 only (ahead of CAV_1)
  id 5     static car world (-5, -0.04)     behind CAV_EGO, visible to ego only
"""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import numpy as np


def make_pose(x: float, y: float, yaw: float = 0.0) -> list[float]:
    c, s = float(np.cos(yaw)), float(np.sin(yaw))
    return [c, -s, 0.0, x, s, c, 0.0, y, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]


def car(oid: int, x: float, y: float, yaw: float = 0.0) -> dict[str, float | int]:
    return {"id": oid, "x": x, "y": y, "z": 0.0, "l": 4.5, "w": 2.0, "h": 1.6, "yaw_rad": yaw}


def make_frame(
    scene: int,
    t: int,
    g: int,
    objects: list[dict],
    visible: dict,
    ego_pose: list[float] | None,
    cav1_pose: list[float] | None,
) -> dict[str, object]:
    poses = None
    if ego_pose is not None and cav1_pose is not None:
        poses = {"ego_lidar_to_world": ego_pose, "cav1_lidar_to_world": cav1_pose, "source": "test"}
    return {
        "v": "1.0.0",
        "split": "test",
        "scene_index": scene,
        "frame": t,
        "global_frame": g,
        "objects": objects,
        "visible_to": visible,
        "poses": poses,
    }


def scenario_kit() -> list[dict[str, object]]:
    frames = []
    for t in range(32):
        ex = float(t)
        world = {
            1: (25.6 + 0.5 * t, 3.3),
            2: (12.0, 2.4),
            3: (20.0, -1.5),
            4: (45.0 + 2.0 * t, 3.5),
            5: (-5.0, -0.04),
        }
        objs = [car(i, wx - ex, wy) for i, (wx, wy) in world.items()]
        visible = {"ego": [1, 2, 5], "cav1": [2, 3, 4]}
        ego_pose = make_pose(ex, 0.0)
        cav1_pose = make_pose(25.0 + 0.5 * t, 3.0) if t < 31 else None
        frames.append(make_frame(0, t, t, objs, visible, ego_pose, cav1_pose))
    for t in range(5):
        frames.append(
            make_frame(
                1,
                t,
                32 + t,
                [car(9, 10.0, 0.0)],
                {"ego": [9], "cav1": []},
                make_pose(float(t), 0.0),
                make_pose(5.0, 5.0),
            )
        )
    return frames


def moving_kit(
    n_frames: int = 40, n_scenes: int = 1, first_scene: int = 0, first_global: int = 0
) -> list[dict[str, object]]:
    """Busier kit (several usable frames, turning CAV_1, crossing traffic) for round trips."""
    frames = []
    g = first_global
    for scene in range(first_scene, first_scene + n_scenes):
        for t in range(n_frames):
            ex, ey = 2.0 * t, 0.0
            yaw1 = 0.01 * t
            c1 = (30.0 + 1.5 * t, 4.0 + 0.02 * t * t)
            world = {
                10: (c1[0] + 0.3, c1[1] - 0.2),
                11: (15.0 + 1.0 * t, -3.0),
                12: (40.0, 6.0 - 0.3 * t),
                13: (70.0 + 0.5 * t, 2.0),
                14: (25.0, -8.0),
                15: (55.0 - 1.0 * t, -2.5),
                16: (90.0, 5.0 + 0.1 * scene),
            }
            objs = [car(i, wx - ex, wy - ey, 0.1 * (i % 3)) for i, (wx, wy) in world.items()]
            visible = {"ego": [10, 11, 14, 16], "cav1": [12, 13, 15, 16]}
            frames.append(
                make_frame(
                    scene, t, g, objs, visible, make_pose(ex, ey), make_pose(c1[0], c1[1], yaw1)
                )
            )
            g += 1
    return frames


def write_kit(frames: list[dict[str, object]], path: Path) -> Path:
    with gzip.open(path, "wt", encoding="utf-8") as fh:
        for f in frames:
            fh.write(json.dumps(f) + "\n")
    return path


def move_world(frames: list[dict[str, object]], x: float, y: float, yaw: float) -> list[dict]:
    """The same kit in another world frame: every pose left-multiplied by one rigid transform
    (boxes are in the ego frame, so they do not change). Far from the origin and turned, the
    float32 products inv(P)·P are no longer exact, as on real poses."""
    world = np.asarray(make_pose(x, y, yaw)).reshape(4, 4)
    out = []
    for f in frames:
        poses = f["poses"]
        if isinstance(poses, dict):
            poses = dict(poses)
            for key in ("ego_lidar_to_world", "cav1_lidar_to_world"):
                if poses.get(key) is not None:
                    poses[key] = (world @ np.asarray(poses[key]).reshape(4, 4)).ravel().tolist()
        out.append(dict(f, poses=poses))
    return out


def with_poses_only(frames: list[dict[str, object]], keep: range) -> list[dict[str, object]]:
    """The kit with ``poses`` set to null outside the frames in ``keep`` (as in a real kit)."""
    return [f if f["frame"] in keep else dict(f, poses=None) for f in frames]
