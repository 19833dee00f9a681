"""V2V-GoT-QA question generator (NQ1–NQ9) from kit frames with poses (BENCHMARK.md §3-4).

    generate_questions(frames, *, rules="official") -> list[QARecord]
    generate_question_set(frames, *, rules="official") -> QuestionSet (records + counts)

``frames`` are kit frame dicts (as ``load_kit_frames`` returns them) or ``KitFrame`` objects.
A frame is used when it and its 30 successors (3 s at 10 Hz) exist in the same scene with both
CAVs' poses; other frames are skipped and counted per reason (``SKIP_NO_POSE``: the frame has no
poses; ``SKIP_NO_FUTURE``: a successor is missing or has none; ``SKIP_NO_VISIBILITY``: the
frame has its window but cannot say what each CAV perceives, ``bench.kit.has_known_visibility``),
never guessed. Records come node
by node (NQ1 … NQ9); inside a node frame by frame, CAV_EGO's record before CAV_1's; ``id``
restarts at 0 per node as in the official per-node files, and ``qa_type_id`` (11..19) names the
node. ``local_timestamp_index`` is the kit's ``frame`` (the index in the scene from its frame 0),
also when a kit starts later in a scene.

The numbers of a frame (locations, futures, notable objects, occluders) come from
``bench.frame_state``, which follows the official arithmetic product by product and dtype by
dtype; this module turns them into texts and records.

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

from gmark_rdf.bench.frame_state import (
    AskerState,
    FrameState,
    compute_cav_future,
    compute_frame_state,
    compute_future_boxes,
    frame_pose,
    frame_window,
    frames_by_scene,
    other_asker,
)
from gmark_rdf.bench.kit import JsonDict, KitFrame, parse_kit_frame
from gmark_rdf.bench.records import ASKERS, FutureGroundTruth, QARecord
from gmark_rdf.errors import InputError
from gmark_rdf.qa import text as T
from gmark_rdf.qa.chain import chain_context as qa_chain_context
from gmark_rdf.qa.classes import compute_action, compute_speed_steering
from gmark_rdf.qa.rules import Rules, get_rules

NEARBY_CAV_RADII_M: tuple[int, ...] = (10, 20, 30, 40, 50)
SKIP_NO_POSE = "no_pose"
SKIP_NO_FUTURE = "no_future_window"
SKIP_NO_VISIBILITY = "no_visibility"
SKIP_REASONS: tuple[str, ...] = (SKIP_NO_POSE, SKIP_NO_FUTURE, SKIP_NO_VISIBILITY)


@dataclass(frozen=True, slots=True, kw_only=True)
class SkippedFrame:
    """A kit frame without questions and why (one of ``SKIP_REASONS``)."""

    scenario_index: int
    frame: int
    reason: str


@dataclass(frozen=True, slots=True, kw_only=True)
class QuestionSet:
    records: tuple[QARecord, ...]
    n_frames: int
    n_frames_used: int
    skipped: tuple[SkippedFrame, ...]

    @property
    def n_frames_skipped(self) -> int:
        return len(self.skipped)

    def skipped_by_reason(self) -> dict[str, int]:
        """Skipped frames per reason, every reason listed (0 when none)."""
        counts = dict.fromkeys(SKIP_REASONS, 0)
        for s in self.skipped:
            counts[s.reason] += 1
        return counts


# --- per-node texts -----------------------------------------------------------------------------


def _xy(p: np.ndarray) -> tuple[float, float]:
    return (float(p[0]), float(p[1]))


def _notable_locations(fs: FrameState, c: str) -> list[tuple[float, float]]:
    """Sentence locations of the notable objects; the other CAV's location substitutes."""
    a = fs.askers[c]
    other = fs.askers[other_asker(c)].loc_shown
    cen = fs.centers
    return [other if i == a.other_idx else _xy(cen[n.index]) for i, n in enumerate(a.notable)]


def _moving_objects(fs: FrameState, c: str, *, substitute: bool) -> list[T.MovingObject]:
    a = fs.askers[c]
    other = fs.askers[other_asker(c)]
    cen = fs.centers
    out = []
    for i, n in enumerate(a.notable):
        if substitute and i == a.other_idx:
            loc, fut = other.loc_shown, _xy(other.te[29])
        else:
            loc, fut = _xy(cen[n.index]), _xy(a.futures[i][29])
        out.append(T.MovingObject(location=loc, action=a.actions[i], future=fut))
    return out


def _visible_flags(fs: FrameState, c: str) -> list[bool]:
    vis = fs.frame.visible_to(c)
    return [n.object_id in vis for n in fs.askers[c].notable]


def _nq6_answer(fs: FrameState, c: str) -> str:
    o = other_asker(c)
    other = fs.askers[o]
    return T.answer_nq6(
        other_cav=o,
        location=other.loc_shown,
        action=compute_action(other.loc, other.te),
        future=_xy(other.te[29]),
        is_notable=fs.askers[c].other_idx >= 0,
    )


def _nq4_sentences(fs: FrameState, c: str, *, trailing_empty: bool) -> str:
    locs = _notable_locations(fs, c)
    if not locs:
        return "There is no notable object. " if trailing_empty else "There is no notable object."
    return T.answer_nq4(locs)


def _texts(fs: FrameState, c: str, rules: Rules) -> dict[int, tuple[str, str]]:
    """(question, answer) per node for one asker."""
    a = fs.askers[c]
    te6 = T.format_future(a.te, 6)
    q = {n: T.question_text(n, asker=c, location=a.loc_shown, te6=te6) for n in range(1, 10)}
    locs = _notable_locations(fs, c)
    vis = _visible_flags(fs, c)
    cen = fs.centers
    ans: dict[int, str] = {}
    ans[1] = T.answer_nq1([p for p, v in zip(locs, vis, strict=True) if v])
    # Official NQ2 centres are float32 box parameters, so they round in float32.
    ans[2] = T.answer_nq2(
        [(T.round_float32(cen[i, 0]), T.round_float32(cen[i, 1])) for i in a.occluders]
    )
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
    o = other_asker(c)
    phrase6 = T.CONTEXT_PHRASE_NQ6.format(
        name=T.CAV_NAMES[o],
        loc=T.format_point(*fs.askers[o].loc_shown),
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


def _nq8_indices(a: AskerState) -> tuple[int, int]:
    ss = compute_speed_steering(np.zeros(2), a.ts)
    return ss.speed_idx, ss.steering_idx


def _records_for(fs: FrameState, c: str, rules: Rules, next_ids: dict[int, int]) -> list[QARecord]:
    a = fs.askers[c]
    texts = _texts(fs, c, rules)
    ss = compute_speed_steering(np.zeros(2), a.ts)
    actions = tuple(float(x) for x in a.actions) if a.actions else (-1,)
    dists = tuple(n.distance_m for n in a.notable) or None
    steps = tuple(float(n.step) for n in a.notable) or None
    other = fs.askers[other_asker(c)]
    # Official: the norm of the difference of the two float32 locations, in float32.
    gap = float(np.linalg.norm(other.loc.astype(np.float32) - a.loc.astype(np.float32)))
    base: dict[str, Any] = dict(
        scenario_index=fs.frame.scene_index,
        local_timestamp_index=fs.frame.frame,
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


def _windows(frames: list[KitFrame]) -> tuple[list[list[KitFrame]], list[SkippedFrame]]:
    """(frames t..t+30) for every usable frame t, and the skipped frames with their reason."""
    by_scene = frames_by_scene(frames)
    usable, skipped = [], []
    for scene in sorted(by_scene):
        table = by_scene[scene]
        for t in sorted(table):
            window = frame_window(table, t)
            if window is not None and table[t].visibility_known:
                usable.append(window)
            elif window is not None:
                skipped.append(
                    SkippedFrame(scenario_index=scene, frame=t, reason=SKIP_NO_VISIBILITY)
                )
            else:
                reason = SKIP_NO_FUTURE if table[t].has_poses else SKIP_NO_POSE
                skipped.append(SkippedFrame(scenario_index=scene, frame=t, reason=reason))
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
    for window in windows:
        fs = compute_frame_state(window, r)
        for c in ASKERS:
            for rec in _records_for(fs, c, r, next_ids):
                per_node[rec.node].append(rec)
    records = tuple(rec for n in range(1, 10) for rec in per_node[n])
    return QuestionSet(
        records=records, n_frames=len(parsed), n_frames_used=len(windows), skipped=tuple(skipped)
    )


def no_usable_frame_error(kit: object, n_frames: int, skipped: dict[str, int]) -> InputError:
    """The error of a kit none of whose frames gives questions (``bench questions`` and
    ``bench make`` alike), with the skip counts."""
    return InputError(
        f"{kit}: no frame of its {n_frames} can become a benchmark frame ("
        + ", ".join(f"{n} {r}" for r, n in skipped.items())
        + "); questions need frames with CAV_EGO and CAV_1 poses and visibility lists and the "
        "30 frames after them with poses (the real train split has no poses: make a kit with "
        "gmark sim)"
    )


def check_usable(qs: QuestionSet, kit: object) -> QuestionSet:
    """``qs`` if at least one frame gave questions, else ``no_usable_frame_error``."""
    if not qs.n_frames_used:
        raise no_usable_frame_error(kit, qs.n_frames, qs.skipped_by_reason())
    return qs


def generate_questions(
    frames: Iterable[JsonDict | KitFrame],
    *,
    rules: str | Rules = "official",
) -> list[QARecord]:
    """NQ1–NQ9 question records of every usable frame (see module docstring)."""
    return list(generate_question_set(frames, rules=rules).records)


# --- graph-of-thoughts context from predictions -------------------------------------------------


def chain_context(record: QARecord, parent_texts: Sequence[str]) -> QARecord:
    """The record with its context rebuilt from parent *predictions* (``qa.chain``); NQ8's
    phrase names the record's TE6."""
    question = qa_chain_context(
        record.node, record.question, parent_texts, plan_text=record.future_trajectory_str_in_ego
    )
    return replace(record, question=question)


# --- ground-truth boxes for the NQ9 collision rate ----------------------------------------------


def future_boxes_from_kit(
    frames: Iterable[JsonDict | KitFrame],
    records: Iterable[QARecord],
) -> dict[tuple[int, int], FutureGroundTruth]:
    """For each NQ9 record whose frame window (t … t+30, with poses) is in the kit: the boxes
    per waypoint frame in ego(t), asker's own body left out (as stored by the generator).
    Records are located by (scenario_index, local_timestamp_index = frame); values are
    (boxes per waypoint, CAV_EGO yaw per waypoint)."""
    by_scene = frames_by_scene(_as_frames(frames))
    out: dict[tuple[int, int], FutureGroundTruth] = {}
    for rec in records:
        table = by_scene.get(rec.scenario_index)
        if rec.node != 9 or not table:
            continue
        window = frame_window(table, rec.local_timestamp_index)
        if window is None:
            continue
        te = compute_cav_future(window, rec.asker_cav_id, frame_pose(window[0], "ego"))
        out[rec.key] = compute_future_boxes(window, te)
    return out
