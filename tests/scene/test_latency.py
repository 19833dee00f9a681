import pytest

from gmark_rdf.scene import check_scene_json, parse_scene
from tests.conftest import agent, obs, scene


def late_partner(age_s: float):
    partner = agent(
        "p",
        x=20.0,
        y=3.5,
        velocity_mps=[10.0, 0.0],
        observations=[obs("p/1", 40.0, 0.0, velocity_mps=[5.0, 1.0]), obs("p/2", 30.0, 0.0)],
        planned_trajectory=[[25.0, 3.5], [30.0, 3.5], [35.0, 3.5]],
        trajectory_dt_s=0.5,
    )
    partner["timestamp_s"] = 10.0 - age_s
    return scene([agent("ego", "ego"), partner])


def test_old_messages_are_brought_forward_by_constant_velocity():
    p = parse_scene(late_partner(0.2)).agents[1]
    assert p.latency_s == pytest.approx(0.2)
    assert p.timestamp_s == 10.0
    assert (p.pose.x_m, p.pose.y_m) == pytest.approx((22.0, 3.5))
    moved, still = p.observations
    assert (moved.x_m, moved.y_m) == pytest.approx((41.0, 0.2))
    assert (still.x_m, still.y_m) == (30.0, 0.0)  # no velocity reported: stays
    # waypoint k at (k+1)·0.5 s after the frame = 0.2 s later along the plan (10 m/s)
    assert p.planned_trajectory.ravel().tolist() == pytest.approx([27.0, 3.5, 32.0, 3.5, 37.0, 3.5])


def test_current_messages_are_unchanged():
    p = parse_scene(late_partner(0.0)).agents[1]
    assert p.latency_s == 0.0
    assert (p.pose.x_m, p.observations[0].x_m) == (20.0, 40.0)


def test_a_message_from_the_future_is_an_error():
    problems = check_scene_json(late_partner(-0.5))
    assert [p.pointer for p in problems] == ["/agents/1/timestamp_s"]


def test_latency_is_recorded_in_the_graph():
    from gmark_rdf.pipeline import build_scene_graph

    quads = build_scene_graph(late_partner(0.1)).quads
    latency = [q for q in quads if q.predicate.value == "https://w3id.org/gmark/ns#latency"]
    assert len(latency) == 1 and float(latency[0].object.value) == pytest.approx(0.1)
