"""Official V2V-GoT npy layout: export, import, file names, scene JSON."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from bench_kits import scenario_kit

from gmark_rdf.bench.assets import (
    compute_boxes_from_corners,
    compute_corners_from_boxes,
    load_v2vgot_assets,
    save_v2vgot_assets,
    to_scene_dict,
)
from gmark_rdf.bench.generate import generate_questions
from gmark_rdf.errors import InputError
from gmark_rdf.scene.parse import parse_scene


def test_corners_round_trip_and_template_order() -> None:
    boxes = np.array([[10.0, -2.0, 0.5, 4.5, 2.0, 1.6, 0.3], [0.0, 0.0, 0.0, 3.0, 1.0, 1.0, -2.0]])
    corners = compute_corners_from_boxes(boxes)
    assert corners.shape == (2, 8, 3)
    # first corner of an unrotated box is (+l/2, -w/2, -h/2) from the centre
    first = compute_corners_from_boxes(np.array([[0, 0, 0, 4.0, 2.0, 1.0, 0.0]]))[0, 0]
    np.testing.assert_allclose(first, [2.0, -1.0, -0.5])
    np.testing.assert_allclose(compute_boxes_from_corners(corners), boxes, atol=1e-9)


def test_export_import_round_trip(tmp_path: Path) -> None:
    frames = scenario_kit()
    frames[0] = dict(
        frames[0],
        detections={
            "ego": [
                {
                    "x": 12.1,
                    "y": 2.3,
                    "z": 0.0,
                    "l": 4.4,
                    "w": 1.9,
                    "h": 1.5,
                    "yaw_rad": 0.05,
                    "score": 0.9,
                }
            ],
            "cav1": [],
        },
    )
    assert save_v2vgot_assets(frames, tmp_path) == 37
    names = {p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*") if p.is_file()}
    for expected in (
        "0000_gt.npy",
        "0000_gt_object_id.npy",
        "0000_gt_object_id_visible_to_ego.npy",
        "0000_gt_object_id_invisible_to_1.npy",
        "ego/0000_pred.npy",
        "1/0000_pred_score.npy",
        "ego/0000_lidar_pose.npy",
        "1/0030_lidar_pose.npy",
        "len_record.json",
    ):
        assert expected in names
    assert "1/0031_lidar_pose.npy" not in names  # frame 31 has no CAV_1 pose
    assert np.load(tmp_path / "0000_gt.npy").shape == (5, 8, 3)
    assert np.load(tmp_path / "0000_gt_object_id_invisible_to_1.npy").tolist() == [1, 5]

    back = load_v2vgot_assets(tmp_path)
    assert len(back) == 37
    assert [(f["scene_index"], f["frame"]) for f in back[30:33]] == [(0, 30), (0, 31), (1, 0)]
    assert back[31]["poses"] is None
    for a, b in zip(frames, back, strict=True):
        assert a["visible_to"] == b["visible_to"]
        assert [o["id"] for o in a["objects"]] == [o["id"] for o in b["objects"]]
        for oa, ob in zip(a["objects"], b["objects"], strict=True):
            assert [oa[k] for k in "xyzlwh"] == pytest.approx([ob[k] for k in "xyzlwh"], abs=1e-4)
    det = back[0]["detections"]["ego"][0]
    assert det["x"] == pytest.approx(12.1, abs=1e-4) and det["score"] == pytest.approx(0.9)
    # the imported kit generates the same questions
    assert [q.answer for q in generate_questions(back)] == [
        q.answer for q in generate_questions(frames)
    ]


def test_import_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such folder"):
        load_v2vgot_assets(tmp_path / "none")
    with pytest.raises(InputError, match=r"NNNN_gt\.npy"):
        load_v2vgot_assets(tmp_path)


def test_scene_dict() -> None:
    frame = dict(
        scenario_kit()[0],
        detections={
            "ego": [],
            "cav1": [
                {
                    "x": 20.0,
                    "y": -1.5,
                    "z": 0.0,
                    "l": 4.5,
                    "w": 2.0,
                    "h": 1.6,
                    "yaw_rad": 0.0,
                    "score": 1.2,
                }
            ],
        },
    )
    scene = to_scene_dict(frame)
    assert scene["version"] == 1 and scene["coordinates"] == "ego"
    assert scene["scene_id"] == "v2vgot-00-0000"
    ego, cav1 = scene["agents"]
    assert ego["role"] == "ego" and cav1["pose"] == pytest.approx(
        {"x_m": 25.0, "y_m": 3.0, "yaw_rad": 0.0}
    )
    assert cav1["observations"][0]["obs_id"] == "cav1/0"
    assert cav1["observations"][0]["confidence"] == 1.0
    # the scene passes the SCENE_FORMAT v1 contract of the core
    assert [a.agent_id for a in parse_scene(scene).agents] == ["ego", "cav1"]
