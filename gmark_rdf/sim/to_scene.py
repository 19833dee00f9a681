"""Kit frame -> scene JSON (SCENE_FORMAT.md, version 1) with a detection profile applied.

Works on kit records with CAV poses: simulated kits, and the frames of a real kit that carry
poses. Each CAV's observations are its detections (``detection.detect_objects``) of the boxes in
its ``visible_to`` list, with the visible fraction re-cast from the kit's boxes (a CAV's own body,
``cav_object_ids`` in simulated kits, else the box centred within 2 m of its LiDAR, is
transparent to its own rays). Partner messages are ``partner_latency_frames`` old and their pose
carries the profile's pose error; in ``coordinates="ego"`` the partner's detections are mapped
into the ego frame with that (erroneous) reported pose, as a receiver would. ``history`` frames
use the same model and are expressed in the current ego frame (oldest first).

Everything a frame draws from its neighbours (history, partner latency, finite-difference
velocities, planned trajectories) stays inside its *pose run*: the consecutive frames around it
(by ``frame`` number) that all carry poses (``compute_pose_run``). The edge of a run is treated
exactly like the start or end of a scene: shorter history, the partner message no older than the
run's first frame, no velocities on the first frame (a forward difference would read the future
frame), fewer waypoints at the end. A frame is never asked for a neighbour's missing pose.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from gmark_rdf.errors import InputError
from gmark_rdf.perception.detection import DetectionProfile, detect_objects, to_observations
from gmark_rdf.sim.geometry import (
    FloatArray,
    compute_relative_pose,
    pose_matrix,
    pose_to_xy_yaw,
    to_local_boxes,
    transform_boxes,
)
from gmark_rdf.sim.kit import cav_key
from gmark_rdf.sim.sensor import SensorConfig, compute_sensor_reading

TRAJECTORY_STEPS = (5, 10, 15, 20, 25, 30)
TRAJECTORY_DT_S = 0.5
FRAME_DT_S = 0.1
COORDINATES = ("ego", "agent")
OWN_BOX_RADIUS_M = 2.0  # a box centred this close to a CAV's LiDAR is its own body (official)


def count_pose_cavs(record: dict[str, Any]) -> int:
    """How many CAVs of the record carry a LiDAR pose: CAV_EGO, CAV_1, CAV_2, ... counted
    until the first one without (0 when CAV_EGO has none)."""
    poses = record.get("poses")
    if not isinstance(poses, dict):
        return 0
    k = 0
    while poses.get(f"{cav_key(k)}_lidar_to_world") is not None:
        k += 1
    return k


def has_poses(record: dict[str, Any]) -> bool:
    """The record carries a LiDAR pose for CAV_EGO and CAV_1 (further CAVs with a pose join
    its scene, ``count_pose_cavs``)."""
    return count_pose_cavs(record) >= 2


def compute_pose_run(records: Sequence[dict[str, Any]], t: int) -> tuple[int, int]:
    """(first, last) indices of the pose run around index ``t``: consecutive frame numbers, every
    one with a pose for each CAV that ``records[t]`` has one for (a third CAV without a pose on
    a neighbour ends the run there). ``records[t]`` must have poses."""
    n = count_pose_cavs(records[t])
    lo = t
    while (
        lo > 0
        and count_pose_cavs(records[lo - 1]) >= n
        and int(records[lo - 1]["frame"]) == int(records[lo]["frame"]) - 1
    ):
        lo -= 1
    hi = t
    while (
        hi + 1 < len(records)
        and count_pose_cavs(records[hi + 1]) >= n
        and int(records[hi + 1]["frame"]) == int(records[hi]["frame"]) + 1
    ):
        hi += 1
    return lo, hi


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
    world = transform_boxes(local, _pose(record, 0))
    ids = np.array([o["id"] for o in objs], dtype=np.int64)
    return world, ids, [o.get("class") or "car" for o in objs]


#: frames (t - 5 … t, 0.5 s) a velocity is fitted on, as a tracker smooths over its history;
#: one-frame differences of real V2V4Real boxes carry 1-5 m/s of annotation and pose jitter
VELOCITY_WINDOW_FRAMES = 5


def _window(t: int, run: tuple[int, int]) -> range:
    """Frames the velocity at ``t`` is fitted on: backward only (never a future frame), inside
    the pose run; a run's first frame has none before it, so no velocity there."""
    return range(max(run[0], t - VELOCITY_WINDOW_FRAMES), t + 1)


def _fit_velocity(times: FloatArray, xy: FloatArray) -> FloatArray:
    """(2,) least-squares slope of positions over times (at least two distinct times)."""
    tc = times - times.mean()
    out: FloatArray = (tc @ (xy - xy.mean(axis=0))) / float(tc @ tc)
    return out


def _velocities(
    records: Sequence[dict[str, Any]], t: int, run: tuple[int, int]
) -> dict[int, FloatArray]:
    """World velocity per object id of frame ``t``: the least-squares fit of its centre over the
    window's frames in which it appears (at least two)."""
    frames = _window(t, run)
    if len(frames) < 2:
        return {}
    tracks: dict[int, list[tuple[float, FloatArray]]] = {}
    for f in frames:
        world, ids, _ = _world_boxes(records[f])
        for j, i in enumerate(ids.tolist()):
            tracks.setdefault(i, []).append((f * FRAME_DT_S, world[j, 0:2]))
    out = {}
    for i, pts in tracks.items():
        if len(pts) >= 2 and pts[-1][0] == t * FRAME_DT_S:
            out[i] = _fit_velocity(np.array([p[0] for p in pts]), np.array([p[1] for p in pts]))
    return out


def _cav_velocity(
    records: Sequence[dict[str, Any]], t: int, k: int, run: tuple[int, int]
) -> FloatArray:
    frames = _window(t, run)
    if len(frames) < 2:
        return np.full(2, np.nan)
    times = np.array([f * FRAME_DT_S for f in frames])
    return _fit_velocity(times, np.array([_pose(records[f], k)[:2, 3] for f in frames]))


def _own_box(
    rec: dict[str, Any], agent_id: str, ids: np.ndarray, pose_w: FloatArray, world: FloatArray
) -> int | None:
    """Index of the CAV's own body: ``cav_object_ids`` (simulated kits), else the box centred
    within ``OWN_BOX_RADIUS_M`` of its LiDAR (real kits list a CAV's body when the other CAV
    annotated it), else None."""
    own = (rec.get("cav_object_ids") or {}).get(agent_id)
    if own is not None:
        return next((j for j, i in enumerate(ids) if int(i) == own), None)
    if not len(world):
        return None
    d = np.hypot(world[:, 0] - pose_w[0, 3], world[:, 1] - pose_w[1, 3])
    j = int(np.argmin(d))
    return j if d[j] < OWN_BOX_RADIUS_M else None


def _r(v: float) -> float:
    x = round(float(v), 3)
    return 0.0 if x == 0 else x


def _velocity_field(v: FloatArray) -> dict[str, list[float]]:
    """``velocity_mps`` when known (finite), else nothing (the scene contract's optional field)."""
    return {"velocity_mps": [_r(v[0]), _r(v[1])]} if np.isfinite(v).all() else {}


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
    run: tuple[int, int],
) -> dict[str, Any]:
    agent_id = cav_key(k)
    tk = max(run[0], t - (profile.partner_latency_frames if k > 0 else 0))
    rec = records[tk]
    frame = int(rec["frame"])
    pose_w = _pose(rec, k)
    world, ids, classes = _world_boxes(rec)
    vel_w = _velocities(records, tk, run)
    own_idx = _own_box(rec, agent_id, ids, pose_w, world)
    reading = compute_sensor_reading(
        pose_w,
        world,
        range_m=sensor.range_for(k),
        n_rays=sensor.n_rays,
        own_box=own_idx,
        height_aware=sensor.height_aware,
        min_visible_height_m=sensor.min_visible_height_m,
    )
    listed = (rec.get("visible_to") or {}).get(agent_id) or []  # unknown: nothing reachable
    reachable = np.isin(ids, np.asarray(listed, dtype=np.int64))
    local = to_local_boxes(world, pose_w)
    rot_w2l = pose_w[:2, :2].T
    unknown = np.full(2, np.nan)  # a velocity the frame's neighbours cannot tell: not reported
    vel_local = np.array([rot_w2l @ vel_w.get(int(i), unknown) for i in ids]).reshape(-1, 2)
    rng = np.random.default_rng([seed, int(rec["scene_index"]), frame, k])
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
        frame=frame,
    )
    rel = compute_relative_pose(pose_w, ref_pose)  # agent (at tk) in the reference ego frame
    if k > 0 and (profile.partner_pose_sigma_m > 0 or profile.partner_yaw_sigma_rad > 0):
        # the reported pose is off by a BEV shift and a turn about the CAV's own position
        noise = rng.normal(0.0, 1.0, 3)
        turn = pose_matrix(0.0, 0.0, profile.partner_yaw_sigma_rad * noise[2])
        rel = rel @ turn
        rel[0, 3] += profile.partner_pose_sigma_m * noise[0]
        rel[1, 3] += profile.partner_pose_sigma_m * noise[1]
    out_boxes, out_vel = det.boxes, det.velocities_mps
    if len(_window(tk, run)) < 2:  # no earlier frame: clutter reports no velocity either
        out_vel = np.full_like(out_vel, np.nan)
    cav_v = rot_w2l @ _cav_velocity(records, tk, k, run)
    future = [tk + s for s in TRAJECTORY_STEPS if tk + s <= run[1]]
    traj_frame = pose_w if coordinates == "agent" else ref_pose
    traj = [compute_relative_pose(_pose(records[f], k), traj_frame)[:2, 3] for f in future]
    if coordinates == "ego":
        rot = rel[:2, :2]
        out_boxes = transform_boxes(det.boxes, rel)
        out_vel = out_vel @ rot.T
        cav_v = rot @ cav_v
    x, y, yaw = pose_to_xy_yaw(rel)
    obs = to_observations(
        agent_id,
        out_boxes,
        det.classes,
        det.confidence,
        det.track_ids,
        velocities_mps=out_vel,
    )
    agent: dict[str, Any] = {
        "agent_id": agent_id,
        "role": "ego" if k == 0 else "partner",
        "pose": {"x_m": _r(x), "y_m": _r(y), "yaw_rad": _r(yaw)},
        "timestamp_s": _r(frame * FRAME_DT_S),
        **_velocity_field(cav_v),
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
    """Scene JSON of ``records[t]`` (``records``: one scene's kit records ordered by frame)."""
    if coordinates not in COORDINATES:
        raise InputError(f"coordinates must be one of {COORDINATES}, not {coordinates!r}")
    if not 0 <= t < len(records):
        raise InputError(f"frame {t} is outside the scene (0..{len(records) - 1})")
    if not has_poses(records[t]):
        raise InputError(
            f"frame {records[t].get('frame')} of scene {records[t].get('scene_index')} has no CAV "
            "poses (the real train split has none); use gmark_rdf.scene.adapters.real_kit for "
            "real frames without poses"
        )
    sensor = sensor or SensorConfig()
    n_cavs = count_pose_cavs(records[t])
    ref = _pose(records[t], 0)
    run = compute_pose_run(records, t)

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
                run=run,
            )
            for k in range(n_cavs)
        ]

    frame = int(records[t]["frame"])
    name = records[t].get("scene_name") or f"scene{records[t].get('scene_index')}"
    sid = scene_id or f"{name}:{frame}"
    scene: dict[str, Any] = {
        "version": 1,
        "scene_id": sid,
        "timestamp_s": _r(frame * FRAME_DT_S),
        "coordinates": coordinates,
        "agents": agents_at(t),
    }
    scene["history"] = [
        {
            "scene_id": sid,
            "timestamp_s": _r(int(records[f]["frame"]) * FRAME_DT_S),
            "coordinates": coordinates,
            "agents": agents_at(f),
        }
        for f in range(max(run[0], t - history), t)
    ]
    return scene
