import copy
from pathlib import Path

import pytest

from gmark_rdf.errors import InputError
from gmark_rdf.perception.detection import ORACLE, REALISTIC, with_overrides
from gmark_rdf.perception.evaluate import evaluate_profile_ap
from gmark_rdf.scene.adapters.real_kit import default_real_dir, iter_real_frames
from gmark_rdf.sim.kit import iter_kit_records

DEV_KIT = default_real_dir().parent / "v2vgot_real_dev" / "test_dev.jsonl.gz"


def _obj(i, x, y, yaw=0.0):
    return {"id": i, "x": x, "y": y, "z": -1.0, "l": 4.6, "w": 1.9, "h": 1.6, "yaw_rad": yaw}


def _record(frame=0, **over):
    rec = {
        "scene_index": 0,
        "scene_name": "s",
        "frame": frame,
        "objects": [
            _obj(9, 31.4, 1.9),  # both CAVs
            _obj(106, -76.0, 1.4, 0.03),  # CAV_1 only
            _obj(117, 0.4, 0.2),  # the ego's own body, annotated by CAV_1
            _obj(50, 20.0, 45.0),  # outside the evaluation range (|y| > 40 m)
        ],
        "visibility_method": "cmp",
        "visible_to": {"ego": [9, 50], "cav1": [9, 106, 117]},
        "poses": None,
        "cav1_in_ego": {"x": -40.0, "y": 1.0, "yaw_rad": 0.0},
    }
    rec.update(over)
    return rec


def test_oracle_ap_is_the_share_each_mode_can_reach():
    report = evaluate_profile_ap([_record(f) for f in range(3)], profile=ORACLE)
    assert report.gt_boxes == 9 and report.frames == 3
    # ego-only reaches 1 of the 3 ground-truth boxes; the out-of-range box is no detection
    assert report.ap["ego_only"] == {"ap50": pytest.approx(100 / 3, abs=0.01), "ap70": 33.33}
    # late fusion: both copies of box 9 are one after NMS, all three found
    assert report.ap["late_fusion"] == {"ap50": 100.0, "ap70": 100.0}
    assert report.detections == {"ego_only": 3, "late_fusion": 9}


def test_partner_pose_error_costs_late_fusion_only():
    recs = [_record(f) for f in range(200)]
    tilted = with_overrides(ORACLE, partner_yaw_sigma_rad=0.05, partner_pose_sigma_m=0.5)
    a = evaluate_profile_ap(recs, profile=ORACLE)
    b = evaluate_profile_ap(recs, profile=tilted)
    assert b.ap["ego_only"] == a.ap["ego_only"]
    assert b.ap["late_fusion"]["ap70"] < b.ap["late_fusion"]["ap50"] < 100.0


def test_unscorable_frames_are_skipped_and_counted():
    recs = [
        _record(0),
        _record(1, visibility_method="unavailable"),
        _record(2, cav1_in_ego=None, visible_to={"ego": [9], "cav1": [117]}),  # no pose at all
    ]
    report = evaluate_profile_ap(recs, profile=ORACLE)
    assert report.frames == 1
    assert report.skipped == {"no per-CAV visibility": 1, "no CAV_1 pose": 1}
    with pytest.raises(InputError, match="no ground-truth box"):
        evaluate_profile_ap(recs[1:], profile=ORACLE)


def test_records_that_are_not_kit_frames_are_input_errors():
    bad = copy.deepcopy(_record())
    del bad["objects"][0]["yaw_rad"]
    with pytest.raises(InputError, match=r"record 1 .*'yaw_rad'"):
        evaluate_profile_ap([bad], profile=ORACLE)
    with pytest.raises(InputError, match="no field 'visible_to'"):
        evaluate_profile_ap([{"scene_index": 0, "frame": 0, "objects": []}], profile=ORACLE)
    with pytest.raises(InputError, match="not a JSON object"):
        evaluate_profile_ap([[1, 2]], profile=ORACLE)


def test_realistic_profile_is_seeded():
    recs = [_record(f) for f in range(20)]
    a = evaluate_profile_ap(recs, profile=REALISTIC, seed=3)
    assert a == evaluate_profile_ap(recs, profile=REALISTIC, seed=3)
    assert a.ap["ego_only"]["ap50"] < 100 / 3 + 0.01  # misses, noise and clutter cost AP


#: REALISTIC's docstring and the README state these (seed 0), AP@0.5 / AP@0.7 in percent.
MEASURED = {
    "train": {"ego_only": (39.69, 21.69), "late_fusion": (56.18, 25.68)},
    "dev": {"ego_only": (31.99, 16.66), "late_fusion": (60.26, 26.73)},
}
PUBLISHED = {"ego_only": (39.8, 22.0), "late_fusion": (55.0, 26.7)}


def _assert_close(report, ref, tol):
    for mode, (ap50, ap70) in ref.items():
        assert report.ap[mode]["ap50"] == pytest.approx(ap50, abs=tol), mode
        assert report.ap[mode]["ap70"] == pytest.approx(ap70, abs=tol), mode


@pytest.mark.shared_data
def test_realistic_ap_on_the_real_dev_sample_is_the_documented_one():
    if not DEV_KIT.is_file():
        pytest.skip(f"real dev sample absent at {DEV_KIT}")
    report = evaluate_profile_ap(iter_kit_records(Path(DEV_KIT)), profile=REALISTIC)
    _assert_close(report, MEASURED["dev"], 0.005)


@pytest.mark.shared_data
@pytest.mark.slow
def test_realistic_ap_on_the_real_train_split_meets_the_published_figures():
    if not (default_real_dir() / "train.jsonl.gz").is_file():
        pytest.skip("real V2V4Real GT kit absent (set GMARK_V2V4REAL_DIR)")
    report = evaluate_profile_ap(iter_real_frames(), profile=REALISTIC)
    _assert_close(report, MEASURED["train"], 0.005)
    _assert_close(report, PUBLISHED, 3.0)
