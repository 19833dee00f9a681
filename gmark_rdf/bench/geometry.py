"""Pure numpy geometry of the V2V-GoT-QA generator (BENCHMARK.md §3-4).

All positions are BEV (x, y) in metres in CAV_EGO's LiDAR frame of the current frame (x forward,
y > 0 to the right). Shapes are given in the docstrings. The speed/steering classifier and the
action rule, which the heads share, are in ``gmark_rdf.qa.classes``.

    compute_relative_pose(pose_a, pose_b)      inv(P_b)·P_a in float32 (frame a -> frame b)
    compute_boxes_overlap(a, b)                oriented-rectangle overlap test (SAT)
"""

from __future__ import annotations

import numpy as np


def compute_relative_pose(pose_a: np.ndarray, pose_b: np.ndarray) -> np.ndarray:
    """(4, 4) float32 transform from frame a to frame b: inv(P_b) · P_a."""
    a = np.asarray(pose_a, dtype=np.float32).reshape(4, 4)
    b = np.asarray(pose_b, dtype=np.float32).reshape(4, 4)
    return (np.linalg.inv(b) @ a).astype(np.float32)


def compute_transform_points(transform: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(N, 2) BEV points (z = 0) mapped by a (4, 4) transform, float32 arithmetic."""
    pts = np.asarray(points, dtype=np.float32).reshape(-1, 2)
    homo = np.concatenate(
        [pts, np.zeros((len(pts), 1), np.float32), np.ones((len(pts), 1), np.float32)], axis=1
    )
    mapped: np.ndarray = homo @ np.asarray(transform, dtype=np.float32).T
    return mapped[:, :2]


def compute_boxes_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test of two BEV rectangles given as (4, 2) corners; overlap means a
    positive common area (touching edges do not overlap, as an IoU > 0 test)."""
    for poly in (a, b):
        for k in range(4):
            edge = poly[(k + 1) % 4] - poly[k]
            axis = np.array([-edge[1], edge[0]])
            pa, pb = a @ axis, b @ axis
            if pa.max() <= pb.min() or pb.max() <= pa.min():
                return False
    return True
