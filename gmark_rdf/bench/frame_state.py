"""Per-frame numbers of the V2V-GoT-QA generator, computed as the official code does.

    frames_by_scene(frames) -> {scene: {frame: KitFrame}}
    frame_window(table, t) -> frames t … t+30 when all exist with poses, else None
    compute_frame_state(window, rules) -> FrameState (both askers' locations and futures, notable
                                          objects with their futures and actions, occluders,
                                          NQ9 collision boxes)
    compute_cav_future(window, cav, ref_pose) -> (30, 2) a CAV's positions t+1 … t+30

Arithmetic follows ``inference.py`` product by product and dtype by dtype: every CAV location and
trajectory point is a translation of ``inv(P_b)·P_a`` in float32 (``compute_relative_pose``, the
official ``x1_to_x2`` on float32 poses), CAV_EGO's own location included — its float32 round-off
prints as ``-0.0`` where the released records do, e.g. ``I am CAV_EGO at (-0.0,0.0).``. CAV
locations and NQ2 occluder centres are float32 scalars there, so they round in float32
(``qa.text.round_float32``, kept as ``AskerState.loc_shown``); box centres of notable objects and
every trajectory are float64 copies of float32 values and round in float64 (``format_number``).
Box centres are read as float32, as the official boxes are.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from gmark_rdf.bench.geometry import compute_relative_pose, compute_transform_points
from gmark_rdf.bench.kit import KitFrame
from gmark_rdf.bench.records import ASKERS, FutureGroundTruth
from gmark_rdf.qa import text as T
from gmark_rdf.qa.classes import compute_action
from gmark_rdf.qa.geometry import (
    OTHER_CAV_MATCH_M,
    Notable,
    compute_box_corners_bev,
    compute_notable_objects,
    compute_occluders,
)
from gmark_rdf.qa.rules import Rules

HORIZON_STEPS = 30
COLLISION_STEPS: tuple[int, ...] = (5, 10, 15, 20, 25, 30)
SELF_BOX_RADIUS_M = 2.0


def other_asker(asker: str) -> str:
    return "1" if asker == "ego" else "ego"


def frames_by_scene(frames: Iterable[KitFrame]) -> dict[int, dict[int, KitFrame]]:
    """scene index -> frame number -> frame."""
    out: dict[int, dict[int, KitFrame]] = {}
    for f in frames:
        out.setdefault(f.scene_index, {})[f.frame] = f
    return out


def frame_window(table: dict[int, KitFrame], t: int) -> list[KitFrame] | None:
    """Frames t … t+30 of one scene when all exist with poses, else None."""
    window = [table.get(t + k) for k in range(HORIZON_STEPS + 1)]
    if all(w is not None and w.has_poses for w in window):
        return [w for w in window if w is not None]
    return None


@dataclass(frozen=True, slots=True, kw_only=True)
class AskerState:
    """Everything the nine answers of one asker at one frame need."""

    loc: np.ndarray  # (2,) asker location, ego frame (float64 copy of the float32 value)
    loc_shown: tuple[float, float]  # the location as printed (rounded in float32)
    te: np.ndarray  # (30, 2) asker future, ego frame
    ts: np.ndarray  # (30, 2) asker future, own frame
    notable: tuple[Notable, ...]
    futures: tuple[np.ndarray, ...]  # (30, 2) per notable object
    actions: tuple[int, ...]
    other_idx: int  # index in notable of the other CAV, or -1
    occluders: tuple[int, ...]


@dataclass(frozen=True, slots=True, kw_only=True)
class FrameState:
    frame: KitFrame
    centers: np.ndarray  # (N, 2) box centres, float64 copies of the float32 values
    askers: dict[str, AskerState]
    pose_ego: tuple[float, ...]
    pose_cav1: tuple[float, ...]
    future_boxes: dict[str, FutureGroundTruth]  # asker -> (boxes per waypoint, ego yaws)


def frame_pose(frame: KitFrame, cav: str) -> np.ndarray:
    """(4, 4) float32 LiDAR pose of ``cav`` ("ego" or "1"); only for frames of a window."""
    p = frame.pose_ego if cav == "ego" else frame.pose_cav1
    assert p is not None  # every frame of a window has poses (frame_window)
    return p


def compute_cav_future(frames: Sequence[KitFrame], cav: str, ref_pose: np.ndarray) -> np.ndarray:
    """(30, 2): ``cav``'s positions at t+1 … t+30 in the frame of ``ref_pose`` (float32 products
    stored as float64, as the official ``np.zeros`` arrays hold them)."""
    return np.stack(
        [
            compute_relative_pose(frame_pose(frames[k], cav), ref_pose)[:2, 3]
            for k in range(1, HORIZON_STEPS + 1)
        ]
    ).astype(np.float64)


def compute_object_future(
    frames: Sequence[KitFrame], obj_id: int, start_xy: np.ndarray
) -> np.ndarray:
    """(30, 2): the id's centre in frame t+k mapped into ego(t); a missing id holds the previous."""
    out = np.zeros((HORIZON_STEPS, 2), dtype=np.float64)
    out[0] = start_xy
    p0 = frame_pose(frames[0], "ego")
    for k in range(1, HORIZON_STEPS + 1):
        fk = frames[k]
        hit = np.nonzero(fk.ids == obj_id)[0]
        if hit.size:
            rel = compute_relative_pose(frame_pose(fk, "ego"), p0)
            out[k - 1] = compute_transform_points(rel, fk.boxes[hit[0], :2])[0]
        elif k > 1:
            out[k - 1] = out[k - 2]
    return out


def compute_future_boxes(frames: Sequence[KitFrame], asker_te: np.ndarray) -> FutureGroundTruth:
    """Per waypoint (frames t+5 … t+30): boxes [x, y, l, w, yaw] in ego(t) without the asker's own
    body (a box centred within 2 m of the asker's true position, which the official collision
    check skips), and CAV_EGO's heading at that frame in ego(t)."""
    p0 = frame_pose(frames[0], "ego")
    out: list[tuple[tuple[float, float, float, float, float], ...]] = []
    yaws: list[float] = []
    for k in COLLISION_STEPS:
        fk = frames[k]
        rel = compute_relative_pose(frame_pose(fk, "ego"), p0)
        xy = compute_transform_points(rel, fk.boxes[:, :2]).astype(np.float64)
        dyaw = float(np.arctan2(rel[1, 0], rel[0, 0]))
        yaws.append(dyaw)
        keep = np.linalg.norm(xy - asker_te[k - 1], axis=1) >= SELF_BOX_RADIUS_M
        out.append(
            tuple(
                (float(x), float(y), float(b[3]), float(b[4]), float(b[6] + dyaw))
                for (x, y), b, kp in zip(xy, fk.boxes, keep, strict=True)
                if kp
            )
        )
    return tuple(out), tuple(yaws)


def compute_frame_state(frames: Sequence[KitFrame], rules: Rules) -> FrameState:
    """Everything the records of frame ``frames[0]`` need (``frames``: its window)."""
    f0 = frames[0]
    p_e = frame_pose(f0, "ego")
    centers = f0.boxes[:, :2].astype(np.float32).astype(np.float64)
    corners = compute_box_corners_bev(f0.boxes[:, [0, 1, 3, 4, 6]])
    locs32: dict[str, np.ndarray] = {}
    tes: dict[str, np.ndarray] = {}
    tss: dict[str, np.ndarray] = {}
    for c in ASKERS:
        p_c = frame_pose(f0, c)
        # CAV_EGO too: inv(P_e)·P_e in float32 is not exactly the identity (official arithmetic).
        locs32[c] = compute_relative_pose(p_c, p_e)[:2, 3]
        tes[c] = compute_cav_future(frames, c, p_e)
        tss[c] = compute_cav_future(frames, c, p_c)
    locs = {c: v.astype(np.float64) for c, v in locs32.items()}
    askers: dict[str, AskerState] = {}
    for c in ASKERS:
        rel_c = compute_relative_pose(frame_pose(f0, c), p_e)
        heading = rel_c[:2, 0].astype(np.float64)
        notable = compute_notable_objects(
            tes[c], centers, f0.ids, locs[c], rules=rules, asker_heading=heading
        )
        futures = tuple(
            compute_object_future(frames, n.object_id, centers[n.index]) for n in notable
        )
        actions = tuple(
            compute_action(centers[n.index], fut) for n, fut in zip(notable, futures, strict=True)
        )
        other = locs[other_asker(c)]
        other_idx = next(
            (
                i
                for i, n in enumerate(notable)
                if np.hypot(*(other - centers[n.index])) < OTHER_CAV_MATCH_M
            ),
            -1,
        )
        viewpoint = locs["1"] if rules.nq2_viewpoint_is_cav1 else locs[c]
        occ = compute_occluders(viewpoint, centers, corners, rules=rules)
        askers[c] = AskerState(
            loc=locs[c],
            loc_shown=(T.round_float32(locs32[c][0]), T.round_float32(locs32[c][1])),
            te=tes[c],
            ts=tss[c],
            notable=tuple(notable),
            futures=futures,
            actions=actions,
            other_idx=other_idx,
            occluders=tuple(occ),
        )
    return FrameState(
        frame=f0,
        centers=centers,
        askers=askers,
        pose_ego=tuple(float(v) for v in np.asarray(f0.pose_ego, np.float32).ravel()),
        pose_cav1=tuple(float(v) for v in np.asarray(f0.pose_cav1, np.float32).ravel()),
        future_boxes={c: compute_future_boxes(frames, tes[c]) for c in ASKERS},
    )
