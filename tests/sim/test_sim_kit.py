import gzip
import json

import numpy as np
import pytest

from gmark_rdf.errors import InputError
from gmark_rdf.sim.geometry import compute_relative_pose, pose_to_xy_yaw
from gmark_rdf.sim.kit import generate_kit, iter_kit_records, load_kit_scene

FIELDS = {
    "v",
    "split",
    "scene_index",
    "scene_name",
    "frame",
    "global_frame",
    "num_frames_in_scene",
    "objects",
    "visibility_method",
    "visible_to",
    "visibility_unknown",
    "poses",
    "cav1_in_ego",
}


def test_kit_is_byte_identical_for_the_same_seed(tmp_path):
    a = generate_kit(out_dir=tmp_path / "a", n_scenes=3, n_frames=8, seed=4)
    b = generate_kit(out_dir=tmp_path / "b", n_scenes=3, n_frames=8, seed=4, workers=2)
    generate_kit(out_dir=tmp_path / "c", n_scenes=3, n_frames=8, seed=5)
    for split in ("train", "val"):
        fa = (tmp_path / "a" / f"{split}.jsonl.gz").read_bytes()
        assert fa == (tmp_path / "b" / f"{split}.jsonl.gz").read_bytes()
        assert fa != (tmp_path / "c" / f"{split}.jsonl.gz").read_bytes()
    assert a["files"] == b["files"] and a["files"]["train"]["frames"] == 16
    manifest = json.loads((tmp_path / "a" / "manifest.json").read_text())
    assert manifest["seed"] == 4 and "sensor" in manifest["config"]
    names = sorted({r["scene_name"] for r in iter_kit_records(tmp_path / "a" / "train.jsonl.gz")})
    plans = manifest["files"]["train"]["scene_plans"]
    assert [n.rsplit("_", 1)[1] for n in names] == [p["layout"] for p in plans]


def test_records_follow_the_real_kit_format(small_scene_records):
    for r in small_scene_records:
        assert set(r) >= FIELDS
        ids = [o["id"] for o in r["objects"]]
        assert len(ids) == len(set(ids))
        assert set(r["visible_to"]) == {"ego", "cav1"}
        for key in ("ego", "cav1"):
            assert set(r["visible_to"][key]) <= set(ids)
        assert r["cav_object_ids"]["ego"] not in r["visible_to"]["ego"]
        assert r["cav_object_ids"]["cav1"] not in r["visible_to"]["cav1"]
        assert r["poses"]["source"] == "sim" and len(r["poses"]["ego_lidar_to_world"]) == 16
        for o in r["objects"]:
            assert -100 <= o["x"] <= 100 and -40 <= o["y"] <= 40


def test_pose_round_trip_through_the_kit(small_scene_records):
    for r in small_scene_records[::10]:
        ego = np.array(r["poses"]["ego_lidar_to_world"]).reshape(4, 4)
        cav1 = np.array(r["poses"]["cav1_lidar_to_world"]).reshape(4, 4)
        x, y, yaw = pose_to_xy_yaw(compute_relative_pose(cav1, ego))
        assert np.allclose(
            [x, y, yaw], [r["cav1_in_ego"][k] for k in ("x", "y", "yaw_rad")], atol=2e-4
        )
        body = {o["id"]: o for o in r["objects"]}.get(r["cav_object_ids"]["cav1"])
        if body is not None:  # the partner's box sits at its LiDAR pose
            assert np.hypot(body["x"] - x, body["y"] - y) < 1e-3


def test_objects_move_consistently_in_the_world(small_scene_records):
    r0, r1 = small_scene_records[10], small_scene_records[11]

    def world(r):
        ego = np.array(r["poses"]["ego_lidar_to_world"]).reshape(4, 4)
        return {o["id"]: ego[:2, :2] @ [o["x"], o["y"]] + ego[:2, 3] for o in r["objects"]}

    w0, w1 = world(r0), world(r1)
    common = set(w0) & set(w1)
    assert common
    assert max(np.hypot(*(w1[i] - w0[i])) for i in common) < 4.0  # < 40 m/s


def test_read_back(tmp_path):
    generate_kit(out_dir=tmp_path, n_scenes=2, n_frames=5, seed=1, val_fraction=0.0)
    recs = list(iter_kit_records(tmp_path))
    assert len(recs) == 10 and [r["frame"] for r in load_kit_scene(tmp_path, 1)] == list(range(5))
    with gzip.open(tmp_path / "train.jsonl.gz", "rt") as fh:
        assert json.loads(fh.readline())["split"] == "train"


def test_reading_something_that_is_not_a_kit_is_an_input_error(tmp_path):
    (tmp_path / "plain.jsonl.gz").write_text('{"v": 1}\n')
    with pytest.raises(InputError, match="not a gzip JSON Lines kit"):
        list(iter_kit_records(tmp_path / "plain.jsonl.gz"))
    generate_kit(out_dir=tmp_path / "kit", n_scenes=1, n_frames=2, seed=1, val_fraction=0.0)
    with gzip.open(tmp_path / "kit" / "train.jsonl.gz", "rt") as fh:
        good = fh.readline()
    with gzip.open(tmp_path / "broken.jsonl.gz", "wt") as fh:
        fh.write(good + '{"v": \n')
    with pytest.raises(InputError, match="line 2 is not JSON"):
        list(iter_kit_records(tmp_path / "broken.jsonl.gz"))
    with gzip.open(tmp_path / "broken.jsonl.gz", "wt") as fh:
        fh.write(good + '{"v": 1}\n')  # JSON, but no kit record: the record check names it
    with pytest.raises(InputError, match=r"broken.jsonl.gz:2 .*/scene_index"):
        list(iter_kit_records(tmp_path / "broken.jsonl.gz"))
