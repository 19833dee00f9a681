import math

import pytest

from gmark_rdf.errors import InputError
from gmark_rdf.perception.detection import ORACLE, REALISTIC, with_overrides
from gmark_rdf.scene.adapters import real_kit as v2v4real
from gmark_rdf.scene.parse import check_scene_json


def _record(**over):
    rec = {
        "v": "1.0.0",
        "split": "train",
        "scene_index": 1,
        "scene_name": "testoutput_CAV_data_x_1",
        "frame": 7,
        "global_frame": 154,
        "num_frames_in_scene": 100,
        "objects": [
            {
                "id": 9,
                "x": 31.4,
                "y": 1.9,
                "z": -1.3,
                "l": 4.9,
                "w": 2.2,
                "h": 1.9,
                "yaw_rad": -0.03,
            },
            {
                "id": 106,
                "x": -76.0,
                "y": 1.4,
                "z": -5.1,
                "l": 6.0,
                "w": 2.2,
                "h": 2.1,
                "yaw_rad": 0.03,
            },
            {
                "id": 117,
                "x": 0.4,
                "y": 0.2,
                "z": -1.0,
                "l": 4.8,
                "w": 2.0,
                "h": 1.6,
                "yaw_rad": 0.0,
            },
        ],
        "visibility_method": "cmp_train_pickle_valid_flags+cav1_selfbox_unresolved",
        "visible_to": {"ego": [9], "cav1": [9, 106, 117]},
        "visibility_unknown": [],
        "poses": None,
        "cav1_in_ego": None,
    }
    rec.update(over)
    return rec


def test_partner_pose_estimate_skips_the_ego_box():
    x, y, yaw, estimated = v2v4real.estimate_partner_pose(_record())
    assert estimated and yaw == 0.0
    assert math.isclose(x, (31.4 - 76.0) / 2) and math.isclose(y, (1.9 + 1.4) / 2)
    exact = v2v4real.estimate_partner_pose(
        _record(cav1_in_ego={"x": -20.0, "y": 1.0, "yaw_rad": 0.1})
    )
    assert exact == (-20.0, 1.0, 0.1, False)


def test_oracle_conversion_keeps_annotation_lists():
    scene = v2v4real.real_frame_to_scene(_record(), profile=ORACLE)
    assert check_scene_json(scene) == []
    assert scene["coordinates"] == "ego" and scene["scene_id"] == "testoutput_CAV_data_x_1:7"
    ego, partner = scene["agents"]
    assert [(o["x_m"], o["y_m"]) for o in ego["observations"]] == [(31.4, 1.9)]
    assert sorted(o["x_m"] for o in partner["observations"]) == [-76.0, 0.4, 31.4]
    assert all("partner_pose_estimated" in o["flags"] for o in partner["observations"])
    assert ego["observations"][0]["track_id"] != partner["observations"][0]["track_id"]


def test_realistic_conversion_is_valid_and_seeded():
    a = v2v4real.real_frame_to_scene(_record(), profile=REALISTIC, seed=1)
    assert check_scene_json(a) == []
    assert a == v2v4real.real_frame_to_scene(_record(), profile=REALISTIC, seed=1)


def test_partner_pose_error_moves_the_partners_boxes_with_its_reported_pose():
    shifted = with_overrides(ORACLE, partner_pose_sigma_m=1.0)
    a = v2v4real.real_frame_to_scene(_record(), profile=ORACLE)
    b = v2v4real.real_frame_to_scene(_record(), profile=shifted)
    assert a["agents"][0] == b["agents"][0]  # the ego's own detections carry no pose error
    pa, pb = a["agents"][1], b["agents"][1]
    dx = pb["pose"]["x_m"] - pa["pose"]["x_m"]
    dy = pb["pose"]["y_m"] - pa["pose"]["y_m"]
    assert math.hypot(dx, dy) > 0.01
    for oa, ob in zip(pa["observations"], pb["observations"], strict=True):
        assert (ob["x_m"] - oa["x_m"], ob["y_m"] - oa["y_m"]) == (
            pytest.approx(dx, abs=2e-3),
            pytest.approx(dy, abs=2e-3),
        )


def test_refusals():
    with pytest.raises(InputError, match="unavailable"):
        v2v4real.real_frame_to_scene(_record(visibility_method="unavailable"), profile=ORACLE)
    with pytest.raises(InputError, match="no CAV poses"):
        v2v4real.real_frame_to_scene(_record(), profile=ORACLE, coordinates="agent")
    with pytest.raises(InputError):
        v2v4real.real_frame_to_scene(_record(), profile=ORACLE, history=2)
    with pytest.raises(InputError, match="no object"):
        v2v4real.estimate_partner_pose(_record(visible_to={"ego": [9], "cav1": [117]}))


def test_missing_kit_names_the_env_var(tmp_path, monkeypatch):
    monkeypatch.setenv(v2v4real.ENV_VAR, str(tmp_path))
    assert v2v4real.default_real_dir() == tmp_path
    with pytest.raises(InputError, match=v2v4real.ENV_VAR):
        next(v2v4real.iter_real_frames())


@pytest.mark.shared_data
def test_real_kit_frames_convert():
    path = v2v4real.default_real_dir() / "train.jsonl.gz"
    if not path.is_file():
        pytest.skip(f"real V2V4Real GT kit absent at {path} (set {v2v4real.ENV_VAR})")
    rec = v2v4real.load_real_frame(1, 353)
    assert rec["scene_index"] == 1 and rec["frame"] == 353 and rec["poses"] is None
    scene = v2v4real.real_frame_to_scene(rec, profile=REALISTIC)
    assert check_scene_json(scene) == []
    oracle = v2v4real.real_frame_to_scene(rec, profile=ORACLE)
    assert len(oracle["agents"][0]["observations"]) == len(rec["visible_to"]["ego"])
    first = next(v2v4real.iter_real_frames())
    assert first["scene_index"] == 0 and first["frame"] == 0
    with pytest.raises(InputError):
        v2v4real.real_frame_to_scene(v2v4real.load_real_frame(8, 0), profile=ORACLE)
