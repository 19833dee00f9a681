"""Generator: exact texts and fields on the hand-built scenario kit (see bench_kits.py)."""

from __future__ import annotations

import numpy as np
import pytest
from bench_kits import car, make_frame, make_pose, move_world, moving_kit, scenario_kit

from gmark_rdf.bench.generate import (
    SKIP_NO_FUTURE,
    SKIP_NO_POSE,
    chain_context,
    future_boxes_from_kit,
    generate_question_set,
    generate_questions,
)
from gmark_rdf.bench.geometry import compute_relative_pose
from gmark_rdf.bench.records import QARecord
from gmark_rdf.qa.text import format_point, round_float32

TE_EGO = "[(5.0,0.0),(10.0,0.0),(15.0,0.0),(20.0,0.0),(25.0,0.0),(30.0,0.0)]"
TE_CAV1 = "[(27.5,3.0),(30.0,3.0),(32.5,3.0),(35.0,3.0),(37.5,3.0),(40.0,3.0)]"


def by(records: list[QARecord], node: int, asker: str) -> QARecord:
    return next(r for r in records if r.node == node and r.asker_cav_id == asker)


@pytest.fixture(scope="module")
def official() -> list[QARecord]:
    return generate_questions(scenario_kit(), rules="official")


@pytest.fixture(scope="module")
def corrected() -> list[QARecord]:
    return generate_questions(scenario_kit(), rules="corrected")


def test_frames_without_a_3s_future_with_poses_are_skipped_and_counted() -> None:
    qs = generate_question_set(scenario_kit())
    # scene 0: frame 0 only (frame 31 lacks CAV_1's pose, so frame 1's window fails); scene 1 too
    # short
    assert (qs.n_frames, qs.n_frames_used, qs.n_frames_skipped) == (37, 1, 36)
    assert len(qs.records) == 18
    # frame 31 of scene 0 has no CAV_1 pose; frames 1..30 and all of scene 1 lack a 3 s future
    assert qs.skipped_by_reason() == {SKIP_NO_POSE: 1, SKIP_NO_FUTURE: 35, "no_visibility": 0}
    assert [(s.scenario_index, s.frame) for s in qs.skipped if s.reason == SKIP_NO_POSE] == [
        (0, 31)
    ]


def test_a_kit_without_poses_yields_no_questions() -> None:
    frames = [dict(f, poses=None) for f in scenario_kit()]
    qs = generate_question_set(frames)
    assert qs.records == () and qs.n_frames_skipped == qs.n_frames == 37


def test_order_ids_and_common_fields(official: list[QARecord]) -> None:
    assert [(r.node, r.asker_cav_id, r.id) for r in official[:4]] == [
        (1, "ego", 0),
        (1, "1", 1),
        (2, "ego", 0),
        (2, "1", 1),
    ]
    r = by(official, 1, "1")
    assert (r.scenario_index, r.local_timestamp_index, r.global_timestamp_index) == (0, 0, 0)
    assert r.future_trajectory_str_in_ego == TE_CAV1
    assert r.future_trajectory_str_in_self == (
        "[(2.5,0.0),(5.0,0.0),(7.5,0.0),(10.0,0.0),(12.5,0.0),(15.0,0.0)]"
    )
    assert r.cav_1_lidar_pose == tuple(float(np.float32(v)) for v in make_pose(25.0, 3.0))
    assert r.cav_ego_lidar_pose[3] == 0.0 and len(r.cav_ego_lidar_pose) == 16
    assert r.qa_type_id == 11


def test_nq1_nq3_nq4_partition_and_other_cav_substitution(official: list[QARecord]) -> None:
    ego1, ego3, ego4 = (by(official, n, "ego") for n in (1, 3, 4))
    assert ego1.question == (
        "I am CAV_EGO at (0.0,0.0). What are the notable objects visible to me near my planned "
        f"future trajectory {TE_EGO}? "
    )
    # id 1 (CAV_1's body at (25.6,3.3), 0.67 m from CAV_1) is written as CAV_1's location
    assert ego1.answer == (
        "There is a car at (12.0,2.4) visible to you. There is a car at (25.0,3.0) visible to you. "
    )
    assert ego3.answer == "There is a car at (20.0,-1.5) invisible to you. "
    assert ego4.answer == (
        "There is a car at (12.0,2.4). There is a car at (20.0,-1.5). "
        "There is a car at (25.0,3.0). "
    )
    assert ego4.distance_to_waypoint == pytest.approx((2.4, 1.5, np.hypot(0.4, 3.3)))
    assert ego4.future_time == (11.0, 19.0, 25.0)
    assert ego4.qa_sub_type == (3.0, 3.0, 0.0)
    assert ego4.question.endswith(
        "Context: Is there anything I need to be aware of given my planned future trajectory? "
        "There is a car at (12.0,2.4) visible to you. There is a car at (20.0,-1.5) invisible to "
        "you. There is a car at (25.0,3.0) visible to you. "
    )


def test_cav1_asker_official_quirk_keeps_its_own_body(official, corrected) -> None:
    o1, o3, o4 = (by(official, n, "1") for n in (1, 3, 4))
    assert o1.question.startswith("I am CAV_1 at (25.0,3.0). ") and TE_CAV1 in o1.question
    assert o1.answer == "There is a car at (45.0,3.5) visible to you. "
    assert o3.answer == "There is a car at (25.6,3.3) invisible to you. "
    assert o4.answer == "There is a car at (25.6,3.3). There is a car at (45.0,3.5). "
    assert o4.distance_to_waypoint == pytest.approx((np.hypot(0.1, 0.3), np.hypot(5.0, 0.5)))
    c3, c4 = by(corrected, 3, "1"), by(corrected, 4, "1")
    assert c3.answer == "There is no notable object invisible to you."
    assert c4.answer == "There is a car at (45.0,3.5). "


def test_nq2_viewpoint_official_is_cav1_for_both_askers(official, corrected) -> None:
    seen_from_cav1 = (
        "There is a car at (20.0,-1.5) obstructing your view. There is a car at "
        "(12.0,2.4) obstructing your view. There is a car at (45.0,3.5) obstructing "
        "your view. "
    )
    assert by(official, 2, "ego").question == (
        "I am CAV_EGO at (0.0,0.0). What objects might obstruct my view?"
    )
    assert by(official, 2, "ego").answer == seen_from_cav1
    assert by(official, 2, "1").answer == seen_from_cav1
    assert by(corrected, 2, "1").answer == seen_from_cav1
    # corrected: from CAV_EGO itself; -0.04 prints as -0.0
    assert by(corrected, 2, "ego").answer == (
        "There is a car at (-5.0,-0.0) obstructing your view. There is a car at (12.0,2.4) "
        "obstructing your view. There is a car at (20.0,-1.5) obstructing your view. "
    )
    assert by(official, 3, "ego").question.endswith(
        "Context: What objects might obstruct my view? " + seen_from_cav1
    )


def test_nq5_nq6_nq7(official, corrected) -> None:
    nq5 = by(official, 5, "ego")
    expected = (
        "There is a car at (12.0,2.4) staying at the same location. The predicted future "
        "trajectory is [(12.0,2.4)]. There is a car at (20.0,-1.5) staying at the same location. "
        "The predicted future trajectory is [(20.0,-1.5)]. There is a car at (25.0,3.0) moving "
        "forward. The predicted future trajectory is [(40.0,3.0)]. "
    )
    assert nq5.answer == expected
    assert nq5.question.endswith(
        "Context: Is there anything I need to be aware of given my planned future trajectory? "
        "There is a car at (12.0,2.4). There is a car at (20.0,-1.5). "
        "There is a car at (25.0,3.0). "
    )
    nq6 = by(official, 6, "ego")
    cav1_sentence = (
        "CAV_1 is at (25.0,3.0) moving forward. Its planned future trajectory is "
        "[(40.0,3.0)]. CAV_1 is a notable object. Its planned future trajectory is "
        "its predicted future trajectory. "
    )
    assert nq6.answer == cav1_sentence
    assert nq6.qa_sub_type == (0,)
    assert nq6.question.endswith(
        f"Context: CAV_1 is at (25.0,3.0). Its planned future trajectory is {TE_CAV1}. Notable "
        "object context: There is a car at (12.0,2.4). There is a car at (20.0,-1.5). There is a "
        "car at (25.0,3.0). "
    )
    assert by(official, 6, "1").answer == (
        "CAV_EGO is at (0.0,0.0) moving forward. Its planned future trajectory is [(30.0,0.0)]. "
        "CAV_EGO is a not notable object. "
    )
    nq7 = by(official, 7, "ego")
    assert nq7.answer == expected
    assert (
        nq7.another_cav_is_notable_object,
        by(official, 7, "1").another_cav_is_notable_object,
    ) == (2, -1)
    assert nq7.has_nearby_cav == ((10, False), (20, False), (30, True), (40, True), (50, True))
    # official NQ7 context keeps the raw box (no substitution); corrected substitutes
    raw = (
        "There is a car at (25.6,3.3) moving forward. "
        "The predicted future trajectory is [(40.6,3.3)]. "
    )
    assert raw + cav1_sentence in nq7.question
    assert raw not in by(corrected, 7, "ego").question
    assert by(official, 8, "ego").question.endswith(
        "Context: Where might those notable objects move in the future if my planned future "
        f"trajectory is {TE_EGO}? " + expected
    )


def test_nq8_nq9(official: list[QARecord]) -> None:
    e8, c8 = by(official, 8, "ego"), by(official, 8, "1")
    assert e8.answer == (
        "The suggested speed setting is: moderate. The suggested steering setting is: straight."
    )
    assert (e8.suggested_speed_idx, e8.suggested_steering_idx, e8.qa_sub_type) == (1, 2, 7)
    assert (e8.dist, e8.angle) == (pytest.approx(5.0), pytest.approx(0.0))
    assert (c8.suggested_speed_idx, c8.qa_sub_type, c8.dist) == (2, 12, pytest.approx(2.5))
    e9, c9 = by(official, 9, "ego"), by(official, 9, "1")
    assert e9.answer == f"The suggested future trajectory is {TE_EGO}."
    assert c9.answer == f"The suggested future trajectory is {TE_CAV1}."
    assert e9.question.endswith(
        "Context: What are the suggested speed and steering settings to avoid collision with "
        "nearby objects? The suggested speed setting is: moderate. The suggested steering setting "
        "is: straight."
    )
    # collision boxes: 6 frames, CAV_1's own body left out for the CAV_1 asker
    assert len(e9.future_boxes_bev) == 6 and len(e9.future_boxes_bev[0]) == 5
    assert len(c9.future_boxes_bev[0]) == 4
    x, y, length, width, yaw = e9.future_boxes_bev[0][1]  # id 2, static, world (12, 2.4)
    assert (x, y, length, width, yaw) == pytest.approx((12.0, 2.4, 4.5, 2.0, 0.0), abs=1e-4)


def test_future_boxes_from_kit_match_the_stored_ones(official: list[QARecord]) -> None:
    nq9 = [r for r in official if r.node == 9]
    got = future_boxes_from_kit(scenario_kit(), nq9)
    assert set(got) == {r.key for r in nq9}
    for r in nq9:
        boxes, yaws = got[r.key]
        assert np.allclose(np.asarray(boxes[5]), np.asarray(r.future_boxes_bev[5]))
        assert yaws == pytest.approx(r.future_ego_yaw_rad)
        assert yaws == pytest.approx([0.0] * 6)


def test_missing_future_id_holds_the_previous_position() -> None:
    frames = []
    for t in range(31):
        objs = [car(1, 8.0 + t, 0.0)] if t < 28 else []  # id 1 lost from frame 28 on
        frames.append(
            make_frame(
                0, t, t, objs, {"ego": [1], "cav1": []}, make_pose(0.0, 0.0), make_pose(-20.0, 0.0)
            )
        )
    qs = generate_questions(frames)
    assert by(qs, 5, "ego").answer == (
        "There is a car at (8.0,0.0) moving forward. The predicted future trajectory is "
        "[(35.0,0.0)]. "
    )


def test_chain_context_uses_predicted_parents(official: list[QARecord]) -> None:
    r3 = chain_context(by(official, 3, "ego"), ["There is no object obstructing your view."])
    assert r3.question.endswith(
        "? Context: What objects might obstruct my view? There is no object obstructing your view. "
    )
    r9 = chain_context(by(official, 9, "1"), ["The suggested speed setting is: fast."])
    assert r9.question.endswith(
        "nearby objects? Context: What are the suggested speed and steering settings to avoid "
        "collision with nearby objects? The suggested speed setting is: fast. "
    )
    r6 = chain_context(by(official, 6, "ego"), ["There is no notable object."])
    assert r6.question.endswith("Notable object context: There is no notable object. ")
    r7 = chain_context(by(official, 7, "ego"), ["A.", "B."])
    assert r7.question.endswith(f"{TE_EGO}? Context: A. B. ")
    assert chain_context(by(official, 1, "ego"), ["x"]) == by(official, 1, "ego")


def test_future_ego_heading_is_stored_for_the_collision_box() -> None:
    def static_car(t: int) -> dict:  # world (30, 5) seen from CAV_EGO turning 0.01 rad per frame
        c, s = np.cos(0.01 * t), np.sin(0.01 * t)
        return car(1, c * 30.0 + s * 5.0, -s * 30.0 + c * 5.0, -0.01 * t)

    frames = [
        make_frame(
            0,
            t,
            t,
            [static_car(t)],
            {"ego": [1], "cav1": []},
            make_pose(0.0, 0.0, 0.01 * t),
            make_pose(-20.0, 0.0),
        )
        for t in range(31)
    ]
    nq9 = by(generate_questions(frames), 9, "ego")
    assert nq9.future_ego_yaw_rad == pytest.approx([0.05, 0.10, 0.15, 0.20, 0.25, 0.30], abs=1e-6)
    # mapped back into ego(t) the static car is at (30, 5) with yaw 0 in every future frame
    for boxes in nq9.future_boxes_bev:
        assert boxes[0] == pytest.approx((30.0, 5.0, 4.5, 2.0, 0.0), abs=1e-4)


def test_cav_locations_are_the_float32_pose_products_signed_zero_included() -> None:
    """CAV_EGO's location is inv(P_e)·P_e in float32, not a hard 0: far from the world origin it
    is a round-off that prints ``-0.0`` where it is negative (as in the released records)."""
    frames = move_world(moving_kit(40), -111.6, 831.9, 1.4659)
    records = generate_questions(frames)
    by_frame = {f["frame"]: f for f in frames}
    shown = set()
    for r in records:
        if r.node != 1:
            continue
        poses = by_frame[r.local_timestamp_index]["poses"]
        p_e = poses["ego_lidar_to_world"]
        p_c = p_e if r.asker_cav_id == "ego" else poses["cav1_lidar_to_world"]
        x, y = compute_relative_pose(np.asarray(p_c), np.asarray(p_e))[:2, 3]
        name = "CAV_EGO" if r.asker_cav_id == "ego" else "CAV_1"
        want = f"I am {name} at {format_point(round_float32(x), round_float32(y))}. "
        assert r.question.startswith(want)
        if r.asker_cav_id == "ego":
            shown.add(want)
    assert "I am CAV_EGO at (-0.0,0.0). " in shown  # the round-off is not exactly zero
    # CAV_1's NQ6 answer names CAV_EGO at the same location as CAV_EGO's own question
    ego_at = {
        r.local_timestamp_index: r.question.split(". ")[0][len("I am CAV_EGO at ") :]
        for r in records
        if r.node == 6 and r.asker_cav_id == "ego"
    }
    for r in records:
        if r.node == 6 and r.asker_cav_id == "1":
            assert r.answer.startswith(f"CAV_EGO is at {ego_at[r.local_timestamp_index]} ")


def test_local_timestamp_index_is_the_frame_index_when_a_kit_starts_later() -> None:
    frames = [f for f in moving_kit(80) if f["frame"] >= 40]  # a cut-out window: frames 40..79
    qs = generate_question_set(frames)
    assert sorted({r.local_timestamp_index for r in qs.records}) == list(range(40, 50))
    assert {r.global_timestamp_index - r.local_timestamp_index for r in qs.records} == {0}
    nq9 = [r for r in qs.records if r.node == 9]
    got = future_boxes_from_kit(frames, nq9)
    assert set(got) == {r.key for r in nq9}
    for r in nq9:
        assert np.allclose(np.asarray(got[r.key][0][5]), np.asarray(r.future_boxes_bev[5]))
