"""V2V-GoT-QA question generator (NQ1–NQ9) from kit frames with poses (BENCHMARK.md §3-4).

    generate_questions(frames, *, rules="official") -> list[QARecord]
    generate_question_set(frames, *, rules="official") -> QuestionSet (records + counts)

``frames`` are kit frame dicts (as ``load_kit_frames`` returns them) or ``KitFrame`` objects.
A frame is used when it and its 30 successors (3 s at 10 Hz) exist in the same scene with both
CAVs' poses; other frames are skipped and counted, never guessed. Records come node by node
(NQ1 … NQ9); inside a node frame by frame, CAV_EGO's record before CAV_1's; ``id`` restarts at 0
per node as in the official per-node files, and ``qa_type_id`` (11..19) names the node.

Contexts are the ones the released files carry (ground-truth parents written inline):
NQ2→3, {1,3}→4, 4→5, 4→6, {5,6}→7, 7→8, 8→9 as ``Context: <parent phrase> <answer>``.
``chain_context(record, parent_texts)`` rebuilds a question with *predicted* parents the way the
official graph-of-thoughts inference does (each parent text followed by one space).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from gmark_rdf.bench.geometry import compute_relative_pose, compute_transform_points
from gmark_rdf.bench.kit import JsonDict, KitFrame, parse_kit_frame
from gmark_rdf.bench.records import ASKERS, FutureGroundTruth, QARecord
from gmark_rdf.qa import text as T
from gmark_rdf.qa.classes import compute_action, compute_speed_steering
from gmark_rdf.qa.geometry import (
    OTHER_CAV_MATCH_M,
    Notable,
    compute_box_corners_bev,
    compute_notable_objects,
    compute_occluders,
)
from gmark_rdf.qa.rules import Rules, get_rules

HORIZON_STEPS = 30
NEARBY_CAV_RADII_M: tuple[int, ...] = (10, 20, 30, 40, 50)
COLLISION_STEPS: tuple[int, ...] = (5, 10, 15, 20, 25, 30)
SELF_BOX_RADIUS_M = 2.0


def _other(asker: str) -> str:
    return "1" if asker == "ego" else "ego"


@dataclass(frozen=True, slots=True, kw_only=True)
class QuestionSet:
    records: tuple[QARecord, ...]
    n_frames: int
    n_frames_used: int
    n_frames_skipped: int


@dataclass(frozen=True, slots=True, kw_only=True)
class _AskerState:
    """Everything the nine answers of one asker at one frame need."""

    loc: np.ndarray  # (2,) asker location, ego frame
    te: np.ndarray  # (30, 2) asker future, ego frame
    ts: np.ndarray  # (30, 2) asker future, own frame
    notable: tuple[Notable, ...]
    futures: tuple[np.ndarray, ...]  # (30, 2) per notable object
    actions: tuple[int, ...]
    other_idx: int  # index in notable of the other CAV, or -1
    occluders: tuple[int, ...]


@dataclass(frozen=True, slots=True, kw_only=True)
class _FrameState:
    frame: KitFrame
    local_index: int
    askers: dict[str, _AskerState]
    pose_ego: tuple[float, ...]
    pose_cav1: tuple[float, ...]
    future_boxes: dict[str, FutureGroundTruth]  # asker -> (boxes per waypoint, ego yaws)


def _pose(frame: KitFrame, cav: str) -> np.ndarray:
    p = frame.pose_ego if cav == "ego" else frame.pose_cav1
    assert p is not None  # guarded by _has_future
    return p


def _object_future(frames: Sequence[KitFrame], obj_id: int, start_xy: np.ndarray) -> np.ndarray:
    """(30, 2): the id's centre in frame t+k mapped into ego(t); a missing id holds the previous."""
    out = np.zeros((HORIZON_STEPS, 2), dtype=np.float64)
    out[0] = start_xy
    p0 = _pose(frames[0], "ego")
    for k in range(1, HORIZON_STEPS + 1):
        fk = frames[k]
        hit = np.nonzero(fk.ids == obj_id)[0]
        if hit.size:
            rel = compute_relative_pose(_pose(fk, "ego"), p0)
            out[k - 1] = compute_transform_points(rel, fk.boxes[hit[0], :2])[0]
        elif k > 1:
            out[k - 1] = out[k - 2]
    return out


def _future_boxes(frames: Sequence[KitFrame], asker_te: np.ndarray) -> FutureGroundTruth:
    """Per waypoint (frames t+5 … t+30): boxes [x, y, l, w, yaw] in ego(t) without the asker's own
    body (a box centred within 2 m of the asker's true position, which the official collision
    check skips), and CAV_EGO's heading at that frame in ego(t)."""
    p0 = _pose(frames[0], "ego")
    out: list[tuple[tuple[float, float, float, float, float], ...]] = []
    yaws: list[float] = []
    for k in COLLISION_STEPS:
        fk = frames[k]
        rel = compute_relative_pose(_pose(fk, "ego"), p0)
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


def _frame_state(frames: Sequence[KitFrame], local_index: int, rules: Rules) -> _FrameState:
    f0 = frames[0]
    p_e = _pose(f0, "ego")
    centers = f0.boxes[:, :2]
    corners = compute_box_corners_bev(f0.boxes[:, [0, 1, 3, 4, 6]])
    locs: dict[str, np.ndarray] = {}
    tes: dict[str, np.ndarray] = {}
    tss: dict[str, np.ndarray] = {}
    for c in ASKERS:
        p_c = _pose(f0, c)
        locs[c] = (
            np.zeros(2) if c == "ego" else compute_relative_pose(p_c, p_e)[:2, 3].astype(np.float64)
        )
        tes[c] = np.stack(
            [
                compute_relative_pose(_pose(frames[k], c), p_e)[:2, 3]
                for k in range(1, HORIZON_STEPS + 1)
            ]
        ).astype(np.float64)
        tss[c] = np.stack(
            [
                compute_relative_pose(_pose(frames[k], c), p_c)[:2, 3]
                for k in range(1, HORIZON_STEPS + 1)
            ]
        ).astype(np.float64)
    askers: dict[str, _AskerState] = {}
    for c in ASKERS:
        rel_c = compute_relative_pose(_pose(f0, c), p_e)
        heading = rel_c[:2, 0].astype(np.float64)
        notable = compute_notable_objects(
            tes[c], centers, f0.ids, locs[c], rules=rules, asker_heading=heading
        )
        futures = tuple(_object_future(frames, n.object_id, centers[n.index]) for n in notable)
        actions = tuple(
            compute_action(centers[n.index], fut) for n, fut in zip(notable, futures, strict=True)
        )
        other = locs[_other(c)]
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
        askers[c] = _AskerState(
            loc=locs[c],
            te=tes[c],
            ts=tss[c],
            notable=tuple(notable),
            futures=futures,
            actions=actions,
            other_idx=other_idx,
            occluders=tuple(occ),
        )
    return _FrameState(
        frame=f0,
        local_index=local_index,
        askers=askers,
        pose_ego=tuple(float(v) for v in np.asarray(f0.pose_ego, np.float32).ravel()),
        pose_cav1=tuple(float(v) for v in np.asarray(f0.pose_cav1, np.float32).ravel()),
        future_boxes={c: _future_boxes(frames, tes[c]) for c in ASKERS},
    )


# --- per-node texts -----------------------------------------------------------------------------


def _xy(p: np.ndarray) -> tuple[float, float]:
    return (float(p[0]), float(p[1]))


def _notable_locations(fs: _FrameState, c: str) -> list[tuple[float, float]]:
    """Sentence locations of the notable objects; the other CAV's location substitutes."""
    a = fs.askers[c]
    other = fs.askers[_other(c)].loc
    cen = fs.frame.boxes[:, :2]
    return [_xy(other) if i == a.other_idx else _xy(cen[n.index]) for i, n in enumerate(a.notable)]


def _moving_objects(fs: _FrameState, c: str, *, substitute: bool) -> list[T.MovingObject]:
    a = fs.askers[c]
    other = fs.askers[_other(c)]
    cen = fs.frame.boxes[:, :2]
    out = []
    for i, n in enumerate(a.notable):
        if substitute and i == a.other_idx:
            loc, fut = _xy(other.loc), _xy(other.te[29])
        else:
            loc, fut = _xy(cen[n.index]), _xy(a.futures[i][29])
        out.append(T.MovingObject(location=loc, action=a.actions[i], future=fut))
    return out


def _visible_flags(fs: _FrameState, c: str) -> list[bool]:
    vis = fs.frame.visible_to(c)
    return [n.object_id in vis for n in fs.askers[c].notable]


def _nq6_answer(fs: _FrameState, c: str) -> str:
    o = _other(c)
    other = fs.askers[o]
    return T.answer_nq6(
        other_cav=o,
        location=_xy(other.loc),
        action=compute_action(other.loc, other.te),
        future=_xy(other.te[29]),
        is_notable=fs.askers[c].other_idx >= 0,
    )


def _nq4_sentences(fs: _FrameState, c: str, *, trailing_empty: bool) -> str:
    locs = _notable_locations(fs, c)
    if not locs:
        return "There is no notable object. " if trailing_empty else "There is no notable object."
    return T.answer_nq4(locs)


def _texts(fs: _FrameState, c: str, rules: Rules) -> dict[int, tuple[str, str]]:
    """(question, answer) per node for one asker."""
    a = fs.askers[c]
    te6 = T.format_future(a.te, 6)
    q = {n: T.question_text(n, asker=c, location=_xy(a.loc), te6=te6) for n in range(1, 10)}
    locs = _notable_locations(fs, c)
    vis = _visible_flags(fs, c)
    cen = fs.frame.boxes[:, :2]
    ans: dict[int, str] = {}
    ans[1] = T.answer_nq1([p for p, v in zip(locs, vis, strict=True) if v])
    ans[2] = T.answer_nq2([_xy(cen[i]) for i in a.occluders])
    ans[3] = T.answer_nq3([p for p, v in zip(locs, vis, strict=True) if not v])
    ans[4] = T.answer_nq4(locs)
    ans[5] = T.answer_nq5(_moving_objects(fs, c, substitute=True))
    ans[6] = _nq6_answer(fs, c)
    ans[7] = ans[5]
    ans[8] = T.answer_nq8(*_nq8_indices(a))
    ans[9] = T.answer_nq9([a.te[i] for i in T.WAYPOINT_INDICES_6])

    ctx = T.CONTEXT_MARKER
    q[3] += ctx + T.CONTEXT_PHRASE_NQ3 + ans[2]
    if locs:
        nq4_ctx = "".join(
            f"There is a car at {T.format_point(*p)} {'visible' if v else 'invisible'} to you. "
            for p, v in zip(locs, vis, strict=True)
        )
    else:
        nq4_ctx = "There is no notable object."
    q[4] += ctx + T.CONTEXT_PHRASE_NQ4 + nq4_ctx
    q[5] += ctx + T.CONTEXT_PHRASE_NQ5 + _nq4_sentences(fs, c, trailing_empty=True)
    o = _other(c)
    phrase6 = T.CONTEXT_PHRASE_NQ6.format(
        name=T.CAV_NAMES[o],
        loc=T.format_point(*_xy(fs.askers[o].loc)),
        te6=T.format_future(fs.askers[o].te, 6),
    )
    q[6] += ctx + phrase6 + _nq4_sentences(fs, c, trailing_empty=True)
    nq5_ctx = _moving_objects(fs, c, substitute=not rules.nq7_context_without_substitution)
    q[7] += (
        ctx
        + (
            "".join(T.sentence_moving_object(m) for m in nq5_ctx)
            if nq5_ctx
            else "There is no notable object. "
        )
        + ans[6]
    )
    q[8] += ctx + T.CONTEXT_PHRASE_NQ8.format(te6=te6) + ans[7]
    q[9] += ctx + T.CONTEXT_PHRASE_NQ9 + ans[8]
    return {n: (q[n], ans[n]) for n in range(1, 10)}


def _nq8_indices(a: _AskerState) -> tuple[int, int]:
    ss = compute_speed_steering(np.zeros(2), a.ts)
    return ss.speed_idx, ss.steering_idx


def _records_for(fs: _FrameState, c: str, rules: Rules, next_ids: dict[int, int]) -> list[QARecord]:
    a = fs.askers[c]
    texts = _texts(fs, c, rules)
    ss = compute_speed_steering(np.zeros(2), a.ts)
    actions = tuple(float(x) for x in a.actions) if a.actions else (-1,)
    dists = tuple(n.distance_m for n in a.notable) or None
    steps = tuple(float(n.step) for n in a.notable) or None
    other = fs.askers[_other(c)]
    gap = float(np.hypot(*(other.loc - a.loc)))
    base: dict[str, Any] = dict(
        scenario_index=fs.frame.scene_index,
        local_timestamp_index=fs.local_index,
        global_timestamp_index=fs.frame.global_frame,
        asker_cav_id=c,
        future_trajectory_str_in_ego=T.format_future(a.te, 6),
        future_trajectory_str_in_self=T.format_future(a.ts, 6),
        cav_ego_lidar_pose=fs.pose_ego,
        cav_1_lidar_pose=fs.pose_cav1,
    )
    out = []
    for node in range(1, 10):
        extra: dict[str, Any] = {}
        if node in (1, 3, 4, 5, 7):
            extra.update(distance_to_waypoint=dists, future_time=steps)
        if node == 6:
            extra["qa_sub_type"] = (compute_action(other.loc, other.te),)
        elif node in (8, 9):
            extra.update(
                qa_sub_type=ss.speed_idx * 5 + ss.steering_idx,
                suggested_speed_idx=ss.speed_idx,
                suggested_steering_idx=ss.steering_idx,
                dist=ss.dist,
                angle=ss.angle_deg,
            )
        else:
            extra["qa_sub_type"] = actions
        if node == 7:
            extra.update(
                has_nearby_cav=tuple((k, gap < k) for k in NEARBY_CAV_RADII_M),
                another_cav_is_notable_object=a.other_idx,
            )
        if node == 9:
            extra["future_boxes_bev"], extra["future_ego_yaw_rad"] = fs.future_boxes[c]
        question, answer = texts[node]
        out.append(
            QARecord(
                id=next_ids[node], node=node, question=question, answer=answer, **base, **extra
            )
        )
        next_ids[node] += 1
    return out


# --- driver -------------------------------------------------------------------------------------


def _as_frames(frames: Iterable[JsonDict | KitFrame]) -> list[KitFrame]:
    return [f if isinstance(f, KitFrame) else parse_kit_frame(f, i) for i, f in enumerate(frames)]


def _windows(frames: list[KitFrame]) -> tuple[list[tuple[list[KitFrame], int]], int]:
    """(frames t..t+30, local index) for every usable frame, and the count of skipped frames."""
    by_scene: dict[int, dict[int, KitFrame]] = {}
    for f in frames:
        by_scene.setdefault(f.scene_index, {})[f.frame] = f
    usable, skipped = [], 0
    for scene in sorted(by_scene):
        table = by_scene[scene]
        first = min(table)
        for t in sorted(table):
            window = [table.get(t + k) for k in range(HORIZON_STEPS + 1)]
            if all(w is not None and w.has_poses for w in window):
                usable.append(([w for w in window if w is not None], t - first))
            else:
                skipped += 1
    return usable, skipped


def generate_question_set(
    frames: Iterable[JsonDict | KitFrame],
    *,
    rules: str | Rules = "official",
) -> QuestionSet:
    """All NQ1–NQ9 records of a kit, with counts of used and skipped frames."""
    r = get_rules(rules)
    parsed = _as_frames(frames)
    windows, skipped = _windows(parsed)
    next_ids = dict.fromkeys(range(1, 10), 0)
    per_node: dict[int, list[QARecord]] = {n: [] for n in range(1, 10)}
    for window, local in windows:
        fs = _frame_state(window, local, r)
        for c in ASKERS:
            for rec in _records_for(fs, c, r, next_ids):
                per_node[rec.node].append(rec)
    records = tuple(rec for n in range(1, 10) for rec in per_node[n])
    return QuestionSet(
        records=records, n_frames=len(parsed), n_frames_used=len(windows), n_frames_skipped=skipped
    )


def generate_questions(
    frames: Iterable[JsonDict | KitFrame],
    *,
    rules: str | Rules = "official",
) -> list[QARecord]:
    """NQ1–NQ9 question records of every usable frame (see module docstring)."""
    return list(generate_question_set(frames, rules=rules).records)


# --- graph-of-thoughts context from predictions -------------------------------------------------


def chain_context(record: QARecord, parent_texts: Sequence[str]) -> QARecord:
    """The record with its context rebuilt from parent *predictions* (official temp-QA rule:
    ``Context: <phrase>`` then every parent text followed by one space). NQ1/NQ2 have no context."""
    if record.node in (1, 2):
        return record
    body = record.question.split(T.CONTEXT_MARKER, 1)[0]
    if record.node == 6:
        old = record.question.split(T.CONTEXT_MARKER, 1)[1]
        phrase = old.split("Notable object context: ", 1)[0] + "Notable object context: "
    elif record.node == 9:
        parts = "".join(
            (T.CONTEXT_PHRASE_NQ9 if "speed" in t else "") + t + " " for t in parent_texts
        )
        return replace(record, question=body + T.CONTEXT_MARKER + parts)
    elif record.node == 8:
        phrase = T.CONTEXT_PHRASE_NQ8.format(te6=record.future_trajectory_str_in_ego)
    else:
        phrase = {
            3: T.CONTEXT_PHRASE_NQ3,
            4: T.CONTEXT_PHRASE_NQ4,
            5: T.CONTEXT_PHRASE_NQ5,
            7: T.CONTEXT_PHRASE_NQ7,
        }[record.node]
    context = T.CONTEXT_MARKER + phrase + "".join(t + " " for t in parent_texts)
    return replace(record, question=body + context)


# --- ground-truth boxes for the NQ9 collision rate ----------------------------------------------


def future_boxes_from_kit(
    frames: Iterable[JsonDict | KitFrame],
    records: Iterable[QARecord],
) -> dict[tuple[int, int], FutureGroundTruth]:
    """For each NQ9 record whose frame window (t … t+30, with poses) is in the kit: the boxes
    per waypoint frame in ego(t), asker's own body left out (as stored by the generator).
    Records are located by (scenario_index, local_timestamp_index); values are
    (boxes per waypoint, CAV_EGO yaw per waypoint)."""
    by_scene: dict[int, dict[int, KitFrame]] = {}
    for f in _as_frames(frames):
        by_scene.setdefault(f.scene_index, {})[f.frame] = f
    out: dict[tuple[int, int], FutureGroundTruth] = {}
    for rec in records:
        table = by_scene.get(rec.scenario_index)
        if rec.node != 9 or not table:
            continue
        t = min(table) + rec.local_timestamp_index
        window = [table.get(t + k) for k in range(HORIZON_STEPS + 1)]
        if not all(w is not None and w.has_poses for w in window):
            continue
        p_e = _pose(window[0], "ego")  # type: ignore[arg-type]
        te = np.stack(
            [
                compute_relative_pose(_pose(window[k], rec.asker_cav_id), p_e)[:2, 3]  # type: ignore[arg-type]
                for k in range(1, HORIZON_STEPS + 1)
            ]
        ).astype(np.float64)
        out[rec.key] = _future_boxes(window, te)  # type: ignore[arg-type]
    return out
