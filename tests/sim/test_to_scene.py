import math

import numpy as np
import pytest

from gmark_rdf.errors import InputError
from gmark_rdf.perception.detection import ORACLE, REALISTIC
from gmark_rdf.sim.to_scene import frame_to_scene


@pytest.mark.parametrize("coordinates", ["ego", "agent"])
@pytest.mark.parametrize("profile", [ORACLE, REALISTIC])
def test_conversion_is_valid(small_scene_records, profile, coordinates, assert_valid_scene):
    scene = frame_to_scene(
        small_scene_records, 10, profile=profile, coordinates=coordinates, history=3, seed=1
    )
    assert_valid_scene(scene)
    assert len(scene["history"]) == 3
    assert [h["timestamp_s"] for h in scene["history"]] == [0.7, 0.8, 0.9]
    for a in scene["agents"]:
        assert len(a["planned_trajectory"]) == 6 and a["trajectory_dt_s"] == 0.5
        assert a["sensor_range_m"] > 0


def test_oracle_observations_are_the_visible_ground_truth(small_scene_records):
    t = 12
    rec = small_scene_records[t]
    scene = frame_to_scene(small_scene_records, t, profile=ORACLE, coordinates="ego")
    gt = {o["id"]: o for o in rec["objects"]}
    for k, key in enumerate(("ego", "cav1")):
        obs = scene["agents"][k]["observations"]
        assert len(obs) == len(rec["visible_to"][key])
        pts = sorted((round(o["x_m"], 2), round(o["y_m"], 2)) for o in obs)
        want = sorted((round(gt[i]["x"], 2), round(gt[i]["y"], 2)) for i in rec["visible_to"][key])
        assert np.allclose(pts, want, atol=0.02)
        assert all(o["confidence"] == 1.0 for o in obs)
    cav1 = scene["agents"][1]["pose"]
    assert np.allclose(
        [cav1["x_m"], cav1["y_m"]], [rec["cav1_in_ego"]["x"], rec["cav1_in_ego"]["y"]], atol=1e-3
    )


def test_agent_coordinates_map_to_ego_coordinates(small_scene_records):
    ego = frame_to_scene(small_scene_records, 20, profile=ORACLE, coordinates="ego")
    agent = frame_to_scene(small_scene_records, 20, profile=ORACLE, coordinates="agent")
    partner = agent["agents"][1]
    p = partner["pose"]
    c, s = math.cos(p["yaw_rad"]), math.sin(p["yaw_rad"])
    for oa, oe in zip(partner["observations"], ego["agents"][1]["observations"], strict=True):
        x = p["x_m"] + c * oa["x_m"] - s * oa["y_m"]
        y = p["y_m"] + s * oa["x_m"] + c * oa["y_m"]
        # 3-decimal rounding of pose yaw and coordinates: < 0.05 m at 100 m
        assert abs(x - oe["x_m"]) < 0.05 and abs(y - oe["y_m"]) < 0.05
    # Planned trajectory in the partner's own frame starts ahead of it (x > 0, small |y|).
    first = partner["planned_trajectory"][0]
    assert first[0] > 0 and abs(first[1]) < abs(first[0])


def test_conversion_is_deterministic_and_seeded(small_scene_records):
    a = frame_to_scene(small_scene_records, 5, profile=REALISTIC, seed=3)
    b = frame_to_scene(small_scene_records, 5, profile=REALISTIC, seed=3)
    c = frame_to_scene(small_scene_records, 5, profile=REALISTIC, seed=4)
    assert a == b and a != c


def test_realistic_profile_adds_noise_and_partner_latency(small_scene_records):
    o = frame_to_scene(small_scene_records, 10, profile=ORACLE)
    r = frame_to_scene(small_scene_records, 10, profile=REALISTIC)
    assert r["agents"][1]["timestamp_s"] == pytest.approx(0.9)  # one frame old
    assert o["agents"][1]["pose"] != r["agents"][1]["pose"]


def test_refusals(small_scene_records):
    with pytest.raises(InputError):
        frame_to_scene(small_scene_records, 999, profile=ORACLE)
    with pytest.raises(InputError):
        frame_to_scene(small_scene_records, 0, profile=ORACLE, coordinates="world")
    no_pose = [dict(r, poses=None) for r in small_scene_records]
    with pytest.raises(InputError):
        frame_to_scene(no_pose, 0, profile=ORACLE)


def _without_poses(records, frames):
    return [dict(r, poses=None) if r["frame"] in frames else r for r in records]


def test_a_frame_after_a_pose_gap_is_built_like_a_scene_start(small_scene_records):
    """Real kits have poses on some frames only: a frame never asks a neighbour without poses
    (history, partner latency, velocities, planned trajectory stay inside its pose run)."""
    records = _without_poses(small_scene_records, set(range(20)) | set(range(33, 45)))
    first = frame_to_scene(records, 20, profile=REALISTIC, history=3)
    assert first["history"] == []
    assert first["agents"][1]["timestamp_s"] == pytest.approx(2.0)  # latency clamped to the run
    # no earlier frame: no velocities (a forward difference would read the next frame)
    assert all("velocity_mps" not in o for o in first["agents"][0]["observations"])
    assert all("velocity_mps" not in a for a in first["agents"])
    later = frame_to_scene(records, 22, profile=REALISTIC, history=3)
    assert [h["timestamp_s"] for h in later["history"]] == [2.0, 2.1]
    # an object the ego's detector also saw in the earlier frames has a velocity now
    seen = {o["track_id"] for h in later["history"] for o in h["agents"][0]["observations"]}
    tracked = [o for o in later["agents"][0]["observations"] if o["track_id"] in seen]
    assert tracked and all("velocity_mps" in o for o in tracked)
    end = frame_to_scene(records, 25, profile=ORACLE)
    assert [len(a["planned_trajectory"]) for a in end["agents"]] == [1, 1]  # frame 30 only


def test_frame_numbers_not_list_positions_name_the_scene(small_scene_records):
    cut = small_scene_records[10:]  # a kit that starts at frame 10
    scene = frame_to_scene(cut, 0, profile=ORACLE)
    assert scene["timestamp_s"] == pytest.approx(1.0)
    assert scene["scene_id"].endswith(":10")
    # five frames later the cut kit has everything the full one uses (velocities are fitted on
    # the 0.5 s before a frame, which the cut kit lacks for frames 10-14)
    assert frame_to_scene(cut, 5, profile=ORACLE) == frame_to_scene(
        small_scene_records, 15, profile=ORACLE
    )
    assert frame_to_scene(cut, 4, profile=ORACLE) != frame_to_scene(
        small_scene_records, 14, profile=ORACLE
    )


def test_own_body_is_found_by_position_without_cav_object_ids(small_scene_records):
    """Real kits have no ``cav_object_ids``; CAV_1 lists CAV_EGO's body, which then surrounds
    CAV_EGO's LiDAR. Make that body taller than the LiDAR: it must stay transparent to its own
    rays (found as the box centred within 2 m), as it is with ``cav_object_ids``."""
    t = next(
        i
        for i, r in enumerate(small_scene_records)
        if r["cav_object_ids"]["ego"] in {o["id"] for o in r["objects"]}
    )

    def tall_ego_body(r):
        own = r["cav_object_ids"]["ego"]
        objs = [dict(o, h=4.0, z=0.0) if o["id"] == own else o for o in r["objects"]]
        return dict(r, objects=objs)

    sim = [tall_ego_body(r) for r in small_scene_records]
    real_like = [{k: v for k, v in r.items() if k != "cav_object_ids"} for r in sim]
    want = frame_to_scene(sim, t, profile=REALISTIC, seed=2)
    assert len(want["agents"][0]["observations"]) > 0
    assert frame_to_scene(real_like, t, profile=REALISTIC, seed=2) == want


def _tilted(pose: list[float], pitch: float, roll: float) -> list[float]:
    """A flat LiDAR pose tilted by pitch and roll about its own origin, raised 7 m."""
    p = np.asarray(pose, dtype=np.float64).reshape(4, 4)
    cp, sp, cr, sr = math.cos(pitch), math.sin(pitch), math.cos(roll), math.sin(roll)
    tilt = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]]) @ np.array(
        [[1, 0, 0], [0, cr, -sr], [0, sr, cr]]
    )
    p[:3, :3] = p[:3, :3] @ tilt
    p[2, 3] += 7.0
    return p.ravel().tolist()


def test_oracle_boxes_are_exact_under_pitched_and_rolled_poses(small_scene_records):
    """Real LiDAR poses have pitch and roll (V2V4Real's ~3°): kit boxes are in CAV_EGO's 3D
    LiDAR frame, so the ego's oracle detections must be the kit's boxes exactly, and CAV_1's,
    mapped back by its exact relative pose, too (the xy block of the poses alone was off by
    z · sin(pitch), decimetres)."""
    records = [dict(r) for r in small_scene_records]
    for r in records:
        r["poses"] = {
            "ego_lidar_to_world": _tilted(r["poses"]["ego_lidar_to_world"], 0.05, -0.03),
            "cav1_lidar_to_world": _tilted(r["poses"]["cav1_lidar_to_world"], -0.02, 0.04),
        }
    t = 12
    rec = records[t]
    scene = frame_to_scene(records, t, profile=ORACLE, coordinates="ego")
    gt = {o["id"]: o for o in rec["objects"]}
    for k, key in enumerate(("ego", "cav1")):
        got = sorted((o["x_m"], o["y_m"]) for o in scene["agents"][k]["observations"])
        want = sorted((round(gt[i]["x"], 3), round(gt[i]["y"], 3)) for i in rec["visible_to"][key])
        assert np.allclose(got, want, atol=1.5e-3), key


@pytest.mark.parametrize("t", [0, 1, 12])
def test_no_future_frame_reaches_a_scene_but_the_planned_trajectories(small_scene_records, t):
    """Only the CAVs' own future poses (their planned trajectories, which the questions state
    anyway) may come from frames after t: moving every object of every later frame changes
    nothing else."""
    later = [dict(r) for r in small_scene_records]
    for r in later[t + 1 :]:
        r["objects"] = [{**o, "x": o["x"] + 7.0, "y": o["y"] - 3.0} for o in r["objects"]]
    for profile in (ORACLE, REALISTIC):
        a = frame_to_scene(small_scene_records, t, profile=profile, history=3, seed=2)
        b = frame_to_scene(later, t, profile=profile, history=3, seed=2)
        assert a == b


def test_velocities_are_fitted_over_half_a_second_as_a_tracker_would(small_scene_records):
    """Real boxes jitter by decimetres from frame to frame: a one-frame difference would report
    ±6 m/s here, the 0.5 s least-squares fit stays within 1 m/s of the truth."""
    records = [dict(r) for r in small_scene_records]
    t = 12
    rec = records[t]
    oid = rec["visible_to"]["ego"][0]
    jitter = {f: 0.3 * (-1) ** f for f in range(len(records))}
    truth = next(o for o in rec["objects"] if o["id"] == oid)
    for f, r in enumerate(records):
        r["objects"] = [
            {**o, "y": o["y"] + jitter[f]} if o["id"] == oid else o for o in r["objects"]
        ]
    plain = frame_to_scene(small_scene_records, t, profile=ORACLE)
    noisy = frame_to_scene(records, t, profile=ORACLE)

    def velocity(scene):
        ego = scene["agents"][0]
        o = min(
            ego["observations"],
            key=lambda o: math.hypot(o["x_m"] - truth["x"], o["y_m"] - truth["y"]),
        )
        return np.asarray(o["velocity_mps"])

    assert np.linalg.norm(velocity(noisy) - velocity(plain)) < 1.0
