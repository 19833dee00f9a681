import copy
import math

import pytest

from gmark_rdf.errors import SceneError
from gmark_rdf.scene import check_scene_json, parse_scene, scene_json_schema
from tests.conftest import agent, obs, scene


def pointers(raw):
    return {p.pointer for p in check_scene_json(raw)}


def test_documented_example_parses(example):
    s = parse_scene(example)
    assert s.scene_id == "demo-0001"
    assert [a.agent_id for a in s.agents] == ["ego", "cav1"]
    o = s.ego.observations[0]
    assert (o.x_m, o.y_m, o.confidence, o.track_id) == (20.5, -0.1, 0.91, "ego-t17")
    assert s.ego.planned_trajectory.shape == (3, 2)


def test_default_box_size_per_class():
    s = parse_scene(scene([agent("e", "ego", observations=[obs("p", 5, 1, cls="pedestrian")])]))
    o = s.observations[0]
    assert (o.length_m, o.width_m) == (0.6, 0.6)


@pytest.mark.parametrize(
    ("mutate", "pointer"),
    [
        (
            lambda r: r["agents"][0]["observations"][0].__setitem__("confidence", "high"),
            "/agents/0/observations/0/confidence",
        ),
        (
            lambda r: r["agents"][0]["observations"][0].__setitem__("x_m", float("nan")),
            "/agents/0/observations/0/x_m",
        ),
        (
            lambda r: r["agents"][0]["observations"][0].__setitem__("y_m", float("inf")),
            "/agents/0/observations/0/y_m",
        ),
        (
            lambda r: r["agents"][0]["observations"][0].__setitem__("class", "tree"),
            "/agents/0/observations/0/class",
        ),
        (
            lambda r: r["agents"][0]["observations"][0].__setitem__("confidence", 1.2),
            "/agents/0/observations/0/confidence",
        ),
        (
            lambda r: r["agents"][0]["observations"][0].__setitem__("length_m", -1.0),
            "/agents/0/observations/0/length_m",
        ),
        (lambda r: r.__setitem__("colour", "red"), "/colour"),
        (lambda r: r.__setitem__("version", 2), "/version"),
        (lambda r: r.__setitem__("scene_id", "has space"), "/scene_id"),
        (
            lambda r: r["agents"][0]["observations"][0].pop("obs_id"),
            "/agents/0/observations/0/obs_id",
        ),
        (lambda r: r["agents"][1].__setitem__("role", "ego"), "/agents"),
        (lambda r: r["agents"][0].__setitem__("role", "partner"), "/agents"),
        (lambda r: r["agents"][1].__setitem__("agent_id", "ego"), "/agents/1/agent_id"),
        (
            lambda r: r["agents"][1]["observations"].append(
                dict(r["agents"][0]["observations"][0])
            ),
            "/agents/1/observations/0/obs_id",
        ),
        (
            lambda r: r["agents"][0]["observations"][0].__setitem__("x_m", 1500.0),
            "/agents/0/observations/0",
        ),
        (  # JSON integers have no size limit; beyond a double's range they are refused
            lambda r: r["agents"][0]["observations"][0].__setitem__("x_m", 10**400),
            "/agents/0/observations/0/x_m",
        ),
        (lambda r: r["agents"][1].__setitem__("sensor_range_m", -(10**400)),
         "/agents/1/sensor_range_m"),
        (
            lambda r: r.__setitem__("history", [{"timestamp_s": 11.0, "coordinates": "agent",
                                                 "agents": r["agents"]}]),
            "/history/0/coordinates",
        ),
        (
            lambda r: r.__setitem__("history", [{"timestamp_s": 99.0, "agents": r["agents"]}]),
            "/history/0/timestamp_s",
        ),
    ],
)
def test_invalid_scenes_name_the_field(example, mutate, pointer):
    mutate(example)
    with pytest.raises(SceneError) as err:
        parse_scene(example)
    found = {p.pointer for p in err.value.problems}
    assert pointer in found, found
    for p in err.value.problems:
        assert p.found and p.expected


def test_every_problem_is_listed(example):
    example["agents"][0]["observations"][0]["confidence"] = 2
    example["agents"][1]["pose"]["x_m"] = "far"
    example["colour"] = example["size"] = "x"  # two unknown fields of one object: both named
    assert pointers(example) == {"/agents/0/observations/0/confidence", "/agents/1/pose/x_m",
                                 "/colour", "/size"}


def test_the_1_km_range_is_measured_from_the_ego():
    # a history frame: the ego was 999 m back along x in the current ego frame
    ego = agent("e", "ego", x=999.0, observations=[obs("near", 1500.0, 0.0)])
    parse_scene(scene([ego]))
    ego["observations"].append(obs("far", -999.0, 0.0))
    assert pointers(scene([ego])) == {"/agents/0/observations/1"}


def test_latency_compensation_that_leaves_the_range_blames_the_message_time():
    partner = agent("p", x=10.0, timestamp_s=9.0, velocity_mps=[5.0, 0.0],
                    observations=[obs("p/1", 20.0, 0.0, velocity_mps=[5.0, 0.0])])
    moved = parse_scene(scene([agent("e", "ego"), partner]))  # 1 s old: moved 5 m
    assert moved.agents[1].observations[0].x_m == pytest.approx(25.0)
    partner["timestamp_s"] = -1.7e9  # epoch seconds against a frame at 10 s
    with pytest.raises(SceneError) as err:
        parse_scene(scene([agent("e", "ego"), partner]))
    (problem,) = err.value.problems
    assert problem.pointer == "/agents/1/timestamp_s"
    assert "older than its frame" in problem.found and "1000 m" in problem.expected


def test_speeds_above_1000_mps_are_errors_of_their_field():
    # 1e308 m/s passed the schema and overflowed the heads' 3 s futures (a 500 on Q5-Q9)
    partner = agent("p", velocity_mps=[1200.0, 0.0],
                    observations=[obs("p/1", 20.0, 0.0, velocity_mps=[1e308, -1e308])])
    problems = check_scene_json(scene([agent("e", "ego"), partner]))
    assert [p.pointer for p in problems] == [
        "/agents/1/velocity_mps", "/agents/1/observations/0/velocity_mps"]
    assert "1000 m/s" in problems[0].expected and "1200" in problems[0].found
    partner["velocity_mps"] = [999.0, 0.0]
    partner["observations"][0]["velocity_mps"] = [0.0, -1000.0]
    parse_scene(scene([agent("e", "ego"), partner]))


def test_a_scene_id_with_a_final_line_break_is_refused(example):
    # Python's re.search lets the schema pattern's `$` match before a final "\n": the scene
    # was stored under an id no URL could name again
    example["scene_id"] = "demo-0001\n"
    (problem,) = check_scene_json(example)
    assert problem.pointer == "/scene_id" and "line break" in problem.expected


def test_json_nested_too_deeply_is_invalid_json_not_a_crash():
    from gmark_rdf.scene.parse import parse_scene_text

    with pytest.raises(SceneError) as err:
        parse_scene_text("[" * 100_000 + "]" * 100_000)
    assert "not valid JSON" in str(err.value)
    assert "nested too deeply" in err.value.problems[0].found


def test_too_many_observations():
    many = [obs(f"o{k}", 1.0, 1.0) for k in range(10_001)]
    problems = check_scene_json(scene([agent("e", "ego", observations=many)]))
    assert [p.pointer for p in problems] == ["/agents"]
    assert "10000" in problems[0].expected


def test_agent_coordinates_are_mapped_into_the_ego_frame():
    partner = agent(
        "p",
        x=10.0,
        y=5.0,
        yaw=math.pi / 2,
        observations=[obs("p/1", 2.0, 0.0, velocity_mps=[1.0, 0.0])],
        planned_trajectory=[[1.0, 0.0]],
    )
    s = parse_scene(scene([agent("e", "ego"), partner], coordinates="agent"))
    o = s.agent("p").observations[0] if hasattr(s, "agent") else s.agents[1].observations[0]
    assert o.x_m == pytest.approx(10.0)
    assert o.y_m == pytest.approx(7.0)
    assert o.yaw_rad == pytest.approx(math.pi / 2)
    assert o.velocity_mps == pytest.approx((0.0, 1.0))
    assert s.agents[1].planned_trajectory[0] == pytest.approx([10.0, 6.0])


def test_agent_coordinates_that_overflow_are_out_of_range_not_accepted():
    partner = agent("p", x=5.0, y=0.0, yaw=math.pi / 4,
                    observations=[obs("p/1", 1.7e308, -1.7e308)])
    with pytest.raises(SceneError) as err:
        parse_scene(scene([agent("e", "ego"), partner], coordinates="agent"))
    assert [p.pointer for p in err.value.problems] == ["/agents/1/observations/0"]


def test_history_must_be_oldest_first(example):
    h1 = copy.deepcopy({"timestamp_s": 11.0, "agents": example["agents"]})
    h2 = copy.deepcopy({"timestamp_s": 11.5, "agents": example["agents"]})
    example["history"] = [h1, h2]
    assert len(parse_scene(example).history) == 2
    example["history"] = [h2, h1]
    assert "/history/1/timestamp_s" in pointers(example)


def _history(example, times):
    example["history"] = [copy.deepcopy({"timestamp_s": t, "agents": example["agents"]})
                          for t in times]
    return [p for p in check_scene_json(example) if p.pointer.startswith("/history")]


@pytest.mark.parametrize(
    ("times", "offending"),
    [
        ([10.0, 11.9, 10.5, 11.0], [1]),  # one frame too late: the later, valid ones are fine
        ([10.0, 10.5, 9.0, 11.0, 11.5], [2]),  # one frame too early
        ([10.0, 10.5, 10.5, 11.0], [2]),  # a repeated time: the second one
        ([10.0, 12.3, 11.0], [1]),  # not older than the scene (12.3)
        ([11.5, 11.0], [1]),  # two swapped: either could move; the later one is named
    ],
)
def test_history_order_names_the_frame_that_breaks_it(example, times, offending):
    problems = _history(example, times)
    assert [p.pointer for p in problems] == [f"/history/{i}/timestamp_s" for i in offending]
    for p in problems:
        assert "oldest first" in p.expected and "12.3" in p.expected
    if times == [10.0, 11.9, 10.5, 11.0]:
        assert "/history/0" in problems[0].found and "/history/2" in problems[0].found


def test_schema_is_valid_json_schema():
    from jsonschema import Draft202012Validator

    Draft202012Validator.check_schema(scene_json_schema())
    assert scene_json_schema()["properties"]["version"] == {"const": 1}


def test_lone_surrogates_are_refused(example):
    example["agents"][0]["observations"][0]["obs_id"] = "bad\ud800id"
    problems = check_scene_json(example)
    assert [p.pointer for p in problems] == ["/agents/0/observations/0/obs_id"]
    assert "Unicode" in problems[0].expected
