import numpy as np

from gmark_rdf.sim.geometry import (
    box_corners,
    compute_relative_pose,
    pose_matrix,
    pose_to_xy_yaw,
    to_local_boxes,
    to_local_xy,
)


def test_pose_round_trip():
    p = pose_matrix(12.0, -3.0, 0.7, 1.8)
    assert np.allclose(pose_to_xy_yaw(p), (12.0, -3.0, 0.7))
    q = pose_matrix(-5.0, 4.0, -2.0, 1.8)
    rel = compute_relative_pose(p, q)  # p in q's frame
    assert np.allclose(q @ rel, p)
    assert np.allclose(compute_relative_pose(q, p) @ rel, np.eye(4))


def test_positive_yaw_turns_x_toward_plus_y():
    p = pose_matrix(0.0, 0.0, np.pi / 2)
    world = p[:2, :2] @ np.array([1.0, 0.0])
    assert np.allclose(world, [0.0, 1.0])


def test_local_boxes_invert_world():
    pose = pose_matrix(100.0, 50.0, 0.3, 1.8)
    boxes = np.array([[110.0, 52.0, 0.8, 4.5, 1.9, 1.6, 0.5]])
    local = to_local_boxes(boxes, pose)
    back = local[:, 0:2] @ pose[:2, :2].T + pose[:2, 3]
    assert np.allclose(back, boxes[:, 0:2])
    assert np.isclose(local[0, 6], 0.2)
    assert np.isclose(local[0, 2], 0.8 - 1.8)
    assert np.allclose(to_local_xy(boxes[:, 0:2], pose), local[:, 0:2])


def test_box_corners():
    c = box_corners(np.array([[0.0, 0.0, 0.0, 4.0, 2.0, 1.0, np.pi / 2]]))[0]
    assert np.allclose(sorted(map(tuple, c.round(6))), sorted([(-1, 2), (1, 2), (1, -2), (-1, -2)]))
