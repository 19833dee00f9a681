"""Kit frame -> scene JSON (SCENE_FORMAT.md, version 1) with a detection profile applied.

Works on simulated kit records (they carry poses). Each CAV's observations are its detections
(``detection.detect_objects``) of the boxes in its ``visible_to`` list, with the visible fraction
re-cast from the kit's boxes. Partner messages are ``partner_latency_frames`` old and their pose
carries the profile's pose error; in ``coordinates="ego"`` the partner's detections are mapped
into the ego frame with that (erroneous) reported pose, as a receiver would. ``history`` frames
use the same model and are expressed in the current ego frame (oldest first).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from gmark_rdf.errors import InputError
from gmark_rdf.perception.detection import DetectionProfile, detect_objects
from gmark_rdf.sim.geometry import (
    FloatArray,
    compute_relative_pose,
    pose_matrix,
    pose_to_xy_yaw,
    to_local_boxes,
    wrap_angle,
)
from gmark_rdf.sim.kit import cav_key
from gmark_rdf.sim.sensor import SensorConfig, compute_sensor_reading

TRAJECTORY_STEPS = (5, 10, 15, 20, 25, 30)
TRAJECTORY_DT_S = 0.5
FRAME_DT_S = 0.1
COORDINATES = ("ego", "agent")


def _pose(record: dict[str, Any], k: int) -> FloatArray:
    return np.asarray(record["poses"][f"{cav_key(k)}_lidar_to_world"], dtype=np.float64).reshape(
        4, 4
    )


def _world_boxes(record: dict[str, Any]) -> tuple[FloatArray, np.ndarray, list[str]]:
    objs = record["objects"]
    local = np.array(
        [[o["x"], o["y"], o["z"], o["l"], o["w"], o["h"], o["yaw_rad"]] for o in objs],
        dtype=np.float64,
    ).reshape(-1, 7)
    ego = _pose(record, 0)
    world = local.copy()
    world[:, 0:2] = local[:, 0:2] @ ego[:2, :2].T + ego[:2, 3]
    world[:, 2] = local[:, 2] + ego[2, 3]
    world[:, 6] = wrap_angle(local[:, 6] + pose_to_xy_yaw(ego)[2])
    ids = np.array([o["id"] for o in objs], dtype=np.int64)
    return world, ids, [o.get("class", "car") for o in objs]


def _velocities(records: Sequence[dict[str, Any]], t: int) -> dict[int, FloatArray]:
    """World velocity per object id by finite difference (t-1 -> t, or t -> t+1 at the start)."""
    a, b = (t - 1, t) if t > 0 else (t, t + 1)
    if b >= len(records):
        return {}
    wa, ia, _ = _world_boxes(records[a])
    wb, ib, _ = _world_boxes(records[b])
    pos_a = {int(i): wa[j, 0:2] for j, i in enumerate(ia)}
    return {
        int(i): (wb[j, 0:2] - pos_a[int(i)]) / FRAME_DT_S
        for j, i in enumerate(ib)
        if int(i) in pos_a
    }


def _cav_velocity(records: Sequence[dict[str, Any]], t: int, k: int) -> FloatArray:
    a, b = (t - 1, t) if t > 0 else (t, min(t + 1, len(records) - 1))
    if a == b:
        return np.zeros(2)
    return (_pose(records[b], k)[:2, 3] - _pose(records[a], k)[:2, 3]) / FRAME_DT_S


def _r(v: float) -> float:
    x = round(float(v), 3)
    return 0.0 if x == 0 else x


def _agent(
    records: Sequence[dict[str, Any]],
    t: int,
    k: int,
    ref_pose: FloatArray,
    *,
    profile: DetectionProfile,
    coordinates: str,
    sensor: SensorConfig,
    seed: int,
) -> dict[str, Any]:
    agent_id = cav_key(k)
    tk = max(0, t - (profile.partner_latency_frames if k > 0 else 0))
    rec = records[tk]
    pose_w = _pose(rec, k)
    world, ids, classes = _world_boxes(rec)
    vel_w = _velocities(records, tk)
    own = rec.get("cav_object_ids", {}).get(agent_id)
    own_idx = next((j for j, i in enumerate(ids) if int(i) == own), None)
    reading = compute_sensor_reading(
        pose_w,
        world,
        range_m=sensor.range_for(k),
        n_rays=sensor.n_rays,
        own_box=own_idx,
        height_aware=sensor.height_aware,
        min_visible_height_m=sensor.min_visible_height_m,
    )
    reachable = np.isin(ids, np.asarray(rec["visible_to"].get(agent_id, []), dtype=np.int64))
    local = to_local_boxes(world, pose_w)
    rot_w2l = pose_w[:2, :2].T
    vel_local = np.array([rot_w2l @ vel_w.get(int(i), np.zeros(2)) for i in ids]).reshape(-1, 2)
    rng = np.random.default_rng([seed, int(rec["scene_index"]), tk, k])
    det = detect_objects(
        profile=profile,
        agent_id=agent_id,
        boxes=local,
        classes=classes,
        ids=ids,
        velocities_mps=vel_local,
        reachable=reachable,
        visible_fraction=reading.visible_fraction,
        range_m=sensor.range_for(k),
        rng=rng,
        seed=seed,
        frame=tk,
    )
    rel = compute_relative_pose(pose_w, ref_pose)  # agent (at tk) in the reference ego frame
    if k > 0 and (profile.partner_pose_sigma_m > 0 or profile.partner_yaw_sigma_rad > 0):
        x, y, yaw = pose_to_xy_yaw(rel)
        noise = rng.normal(0.0, 1.0, 3)
        rel = pose_matrix(
            x + profile.partner_pose_sigma_m * noise[0],
            y + profile.partner_pose_sigma_m * noise[1],
            yaw + profile.partner_yaw_sigma_rad * noise[2],
            rel[2, 3],
        )
    out_boxes, out_vel = det.boxes, det.velocities_mps
    cav_v = rot_w2l @ _cav_velocity(records, tk, k)
    future = [tk + s for s in TRAJECTORY_STEPS if tk + s < len(records)]
    traj_frame = pose_w if coordinates == "agent" else ref_pose
    traj = [compute_relative_pose(_pose(records[f], k), traj_frame)[:2, 3] for f in future]
    if coordinates == "ego":
        rot = rel[:2, :2]
        out_boxes = out_boxes.copy()
        out_boxes[:, 0:2] = det.boxes[:, 0:2] @ rot.T + rel[:2, 3]
        out_boxes[:, 6] = wrap_angle(det.boxes[:, 6] + pose_to_xy_yaw(rel)[2])
        out_vel = det.velocities_mps @ rot.T
        cav_v = rot @ cav_v
    x, y, yaw = pose_to_xy_yaw(rel)
    obs = [
        {
            "obs_id": f"{agent_id}/{j}",
            "class": det.classes[j],
            "x_m": _r(b[0]),
            "y_m": _r(b[1]),
            "z_m": _r(b[2]),
            "length_m": _r(b[3]),
            "width_m": _r(b[4]),
            "height_m": _r(b[5]),
            "yaw_rad": _r(b[6]),
            "confidence": _r(det.confidence[j]),
            "velocity_mps": [_r(out_vel[j, 0]), _r(out_vel[j, 1])],
            "track_id": det.track_ids[j],
        }
        for j, b in enumerate(out_boxes)
    ]
    agent: dict[str, Any] = {
        "agent_id": agent_id,
        "role": "ego" if k == 0 else "partner",
        "pose": {"x_m": _r(x), "y_m": _r(y), "yaw_rad": _r(yaw)},
        "timestamp_s": _r(tk * FRAME_DT_S),
        "velocity_mps": [_r(cav_v[0]), _r(cav_v[1])],
        "sensor_range_m": sensor.range_for(k),
        "observations": obs,
    }
    if traj:
        agent["planned_trajectory"] = [[_r(p[0]), _r(p[1])] for p in traj]
        agent["trajectory_dt_s"] = TRAJECTORY_DT_S
    return agent


def frame_to_scene(
    records: Sequence[dict[str, Any]],
    t: int,
    *,
    profile: DetectionProfile,
    coordinates: str = "ego",
    history: int = 0,
    seed: int = 0,
    sensor: SensorConfig | None = None,
    scene_id: str | None = None,
) -> dict[str, Any]:
    """Scene JSON of frame ``t`` of one simulated scene (``records`` ordered by frame)."""
    if coordinates not in COORDINATES:
        raise InputError(f"coordinates must be one of {COORDINATES}, not {coordinates!r}")
    if not 0 <= t < len(records):
        raise InputError(f"frame {t} is outside the scene (0..{len(records) - 1})")
    if not records[t].get("poses"):
        raise InputError(
            "this kit has no CAV poses (e.g. the real train split); use "
            "gmark_rdf.scene.adapters.real_kit for real frames"
        )
    sensor = sensor or SensorConfig()
    n_cavs = sum(1 for key in records[t]["poses"] if key.endswith("_lidar_to_world"))
    ref = _pose(records[t], 0)

    def agents_at(f: int) -> list[dict[str, Any]]:
        return [
            _agent(
                records,
                f,
                k,
                ref,
                profile=profile,
                coordinates=coordinates,
                sensor=sensor,
                seed=seed,
            )
            for k in range(n_cavs)
        ]

    sid = scene_id or f"{records[t]['scene_name']}:{t}"
    scene: dict[str, Any] = {
        "version": 1,
        "scene_id": sid,
        "timestamp_s": _r(t * FRAME_DT_S),
        "coordinates": coordinates,
        "agents": agents_at(t),
    }
    past = [f for f in range(t - history, t) if f >= 0]
    scene["history"] = [
        {
            "scene_id": sid,
            "timestamp_s": _r(f * FRAME_DT_S),
            "coordinates": coordinates,
            "agents": agents_at(f),
        }
        for f in past
    ]
    return scene
