"""BEV geometry shared by the simulator: poses, boxes, frame changes.

Axes follow BENCHMARK.md §3: x forward, y > 0 to the right, z up, yaw in radians with a
positive yaw turning x toward +y. Every frame (world, LiDAR, ego) uses the same convention,
so a pose is an ordinary rotation about z: ``[[cos, -sin], [sin, cos]]`` maps local (x, y)
into the parent frame. (With y to the right and z up the frame is left-handed in the
physical sense; the algebra is unchanged as long as every frame shares it.)
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


def wrap_angle(angle_rad: FloatArray | float) -> FloatArray:
    """Wrap angles to [-pi, pi)."""
    return (np.asarray(angle_rad, dtype=np.float64) + np.pi) % (2.0 * np.pi) - np.pi


def pose_matrix(x_m: float, y_m: float, yaw_rad: float, z_m: float = 0.0) -> FloatArray:
    """4x4 local->parent transform of a frame at (x, y, z) with heading yaw."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    return np.array(
        [[c, -s, 0.0, x_m], [s, c, 0.0, y_m], [0.0, 0.0, 1.0, z_m], [0.0, 0.0, 0.0, 1.0]],
        dtype=np.float64,
    )


def pose_to_xy_yaw(pose: FloatArray) -> tuple[float, float, float]:
    """(x, y, yaw) of a 4x4 transform (yaw read from the rotation's first column)."""
    return float(pose[0, 3]), float(pose[1, 3]), float(np.arctan2(pose[1, 0], pose[0, 0]))


def compute_relative_pose(pose_a: FloatArray, pose_b: FloatArray) -> FloatArray:
    """rel(P_a, P_b) = inv(P_b) @ P_a: frame a expressed in frame b (BENCHMARK §3)."""
    return np.linalg.inv(pose_b) @ pose_a


def to_local_xy(points_xy: FloatArray, frame_pose: FloatArray) -> FloatArray:
    """(N, 2) parent-frame points -> (N, 2) points in the frame of ``frame_pose``."""
    inv = np.linalg.inv(frame_pose)
    pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    out: FloatArray = pts @ inv[:2, :2].T + inv[:2, 3]
    return out


def to_local_boxes(boxes: FloatArray, frame_pose: FloatArray) -> FloatArray:
    """(N, 7) boxes [x, y, z, l, w, h, yaw] in the parent frame -> same in the local frame.

    Centres go through the full 4x4 inverse (a real LiDAR pose has pitch and roll: its xy block
    alone misplaces a box by z · sin(pitch), decimetres for V2V4Real's poses); yaw is relative
    to the frame's heading in BEV."""
    return transform_boxes(boxes, np.linalg.inv(np.asarray(frame_pose, dtype=np.float64)))


def transform_boxes(boxes: FloatArray, transform: FloatArray) -> FloatArray:
    """(N, 7) boxes mapped by a 4x4 ``transform`` (centres in 3D, yaw by its BEV heading)."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    out = boxes.copy()
    out[:, 0:3] = boxes[:, 0:3] @ transform[:3, :3].T + transform[:3, 3]
    _, _, yaw = pose_to_xy_yaw(transform)
    out[:, 6] = wrap_angle(boxes[:, 6] + yaw)
    return out


def box_corners(boxes: FloatArray) -> FloatArray:
    """(N, 7) boxes -> (N, 4, 2) BEV corners (front-right, front-left, rear-left, rear-right)."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    half_l, half_w = boxes[:, 3] / 2.0, boxes[:, 4] / 2.0
    local = np.stack(
        [
            np.stack([half_l, half_w], axis=1),
            np.stack([half_l, -half_w], axis=1),
            np.stack([-half_l, -half_w], axis=1),
            np.stack([-half_l, half_w], axis=1),
        ],
        axis=1,
    )
    c, s = np.cos(boxes[:, 6]), np.sin(boxes[:, 6])
    rot = np.stack([np.stack([c, -s], axis=1), np.stack([s, c], axis=1)], axis=1)  # (N, 2, 2)
    out: FloatArray = np.einsum("nij,nkj->nki", rot, local) + boxes[:, None, 0:2]
    return out
