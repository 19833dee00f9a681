"""Formatting, templates and parsers of gmark_rdf.qa.text, against BENCHMARK.md §3-5."""

from __future__ import annotations

import numpy as np
import pytest

from gmark_rdf.qa import text as T


@pytest.mark.parametrize(
    ("value", "expected"),
    [
        (8.64, "8.6"),
        (-75.66, "-75.7"),
        (-0.04, "-0.0"),  # negative zero is printed as is
        (-0.0, "-0.0"),
        (0.0, "0.0"),
        (-1e-9, "-0.0"),
        (0.25, "0.2"),  # half to even
        (-0.25, "-0.2"),
        (1.25, "1.2"),
        (2.5, "2.5"),
        (0.75, "0.8"),
        (0.35, "0.4"),  # numpy rounding of the float64 value (10·x = 3.5 -> 4)
        (0.45, "0.4"),
        (12.0, "12.0"),
        (100.04, "100.0"),
    ],
)
def test_format_number(value: float, expected: str) -> None:
    assert T.format_number(value) == expected


def test_format_number_uses_the_float64_value_of_float32_input() -> None:
    # float32(0.35) = 0.3499999940…; as float64 it rounds down, unlike 0.35 itself
    assert T.format_number(np.float32(0.35)) == "0.3"
    assert T.format_number(np.float64(0.35)) == "0.4"


def test_points_and_trajectories_have_no_spaces() -> None:
    assert T.format_point(-75.66, 5.24) == "(-75.7,5.2)"
    assert T.format_trajectory([(1.0, 2.0), (-0.01, 3.15)]) == "[(1.0,2.0),(-0.0,3.2)]"
    traj = np.stack([np.arange(1, 31, dtype=float), np.zeros(30)], axis=1)
    assert (
        T.format_future(traj, 6)
        == "[(5.0,0.0),(10.0,0.0),(15.0,0.0),(20.0,0.0),(25.0,0.0),(30.0,0.0)]"
    )
    assert T.format_future(traj, 1) == "[(30.0,0.0)]"
    with pytest.raises(ValueError):
        T.format_future(traj, 3)


def test_object_templates_end_with_one_space_and_empty_answers_do_not() -> None:
    pts = [(1.0, 2.0), (3.0, -4.0)]
    assert T.answer_nq1(pts) == (
        "There is a car at (1.0,2.0) visible to you. There is a car at (3.0,-4.0) visible to you. "
    )
    assert T.answer_nq1([]) == "There is no notable object visible to you."
    assert T.answer_nq2(pts[:1]) == "There is a car at (1.0,2.0) obstructing your view. "
    assert T.answer_nq2([]) == "There is no object obstructing your view."
    assert T.answer_nq3(pts[1:]) == "There is a car at (3.0,-4.0) invisible to you. "
    assert T.answer_nq3([]) == "There is no notable object invisible to you."
    assert T.answer_nq4(pts) == "There is a car at (1.0,2.0). There is a car at (3.0,-4.0). "
    assert T.answer_nq4([]) == "There is no notable object."


def test_motion_templates() -> None:
    obj = T.MovingObject(location=(12.0, 2.4), action=3, future=(12.0, 2.4))
    assert T.answer_nq5([obj]) == (
        "There is a car at (12.0,2.4) staying at the same location. "
        "The predicted future trajectory is [(12.0,2.4)]. "
    )
    assert T.answer_nq7([]) == "There is no notable object."
    assert T.answer_nq6(
        other_cav="ego", location=(0.0, 0.0), action=1, future=(30.0, -2.0), is_notable=False
    ) == (
        "CAV_EGO is at (0.0,0.0) turning left. Its planned future trajectory is [(30.0,-2.0)]. "
        "CAV_EGO is a not notable object. "
    )
    assert T.answer_nq6(
        other_cav="1", location=(25.0, 3.0), action=0, future=(40.0, 3.0), is_notable=True
    ).endswith(
        "CAV_1 is a notable object. "
        "Its planned future trajectory is its predicted future trajectory. "
    )
    assert T.answer_nq8(3, 1) == (
        "The suggested speed setting is: very slow. "
        "The suggested steering setting is: slightly left."
    )
    assert (
        T.answer_nq9([(1.0, 0.0)] * 2)
        == "The suggested future trajectory is [(1.0,0.0),(1.0,0.0)]."
    )
    with pytest.raises(ValueError):
        T.MovingObject(location=(0.0, 0.0), action=4, future=(0.0, 0.0))


def test_questions() -> None:
    te6 = "[(5.0,0.0)]"
    assert T.question_text(1, asker="ego", location=(0.0, 0.0), te6=te6) == (
        "I am CAV_EGO at (0.0,0.0). What are the notable objects visible to me near my planned "
        "future trajectory [(5.0,0.0)]? "
    )
    assert T.question_text(2, asker="1", location=(-75.66, 5.2), te6=te6) == (
        "I am CAV_1 at (-75.7,5.2). What objects might obstruct my view?"
    )
    assert T.question_text(9, asker="1", location=(1, 1), te6=te6).endswith(
        "What is the suggested future trajectory to avoid collision with nearby objects? "
    )


def test_infer_node() -> None:
    for node in (1, 2, 3, 4, 6, 8, 9):
        assert T.infer_node(T.question_text(node, asker="ego", location=(0, 0), te6="[]")) == node
    q5 = T.question_text(5, asker="ego", location=(0, 0), te6="[]")
    assert (
        T.infer_node(q5 + "Context: " + T.CONTEXT_PHRASE_NQ5 + "There is no notable object. ") == 5
    )
    assert (
        T.infer_node(q5 + "Context: There is no notable object. CAV_1 is a not notable object. ")
        == 7
    )
    assert T.infer_node("hello") is None


def test_parse_points_is_tolerant_and_capped() -> None:
    assert T.parse_points("a (1.5,-2) b ( 3 , 4.25 ) c (5,6) (7,8)") == [
        (1.5, -2.0),
        (3.0, 4.25),
        (5.0, 6.0),
    ]
    assert T.parse_points("(1,2) (x,3) (4,") == [(1.0, 2.0)]
    assert T.parse_points(None) == []
    assert T.parse_points(42) == []
    assert T.parse_points("(1,2)(3,4)", max_points=None) == [(1.0, 2.0), (3.0, 4.0)]


def test_parse_answer_objects_follows_the_official_parser() -> None:
    text = T.answer_nq5(
        [
            T.MovingObject(location=(1.0, 2.0), action=2, future=(3.0, 4.0)),
            T.MovingObject(location=(5.0, 6.0), action=3, future=(5.0, 6.0)),
        ]
    )
    got = T.parse_answer_objects(text, with_future=True)
    assert [(o.location, o.action, o.future) for o in got] == [
        ((1.0, 2.0), 2, (3.0, 4.0)),
        ((5.0, 6.0), 3, (5.0, 6.0)),
    ]
    # unknown action -> 0 ("moving forward"); unparsable future -> the location itself
    got = T.parse_answer_objects(
        "There is a car at (1,2) flying. The predicted future trajectory is [(x,4)].",
        with_future=True,
    )
    assert [(o.location, o.action, o.future) for o in got] == [((1.0, 2.0), 0, (1.0, 2.0))]
    # at most as many objects as "There is a"; parsing stops at the first bad location
    assert T.parse_answer_objects("(1,2) (3,4)", with_future=False) == []
    bad = "There is a car at (1,y). There is a car at (3,4). "
    assert T.parse_answer_objects(bad, with_future=False) == []
    # official quirk: text before the first sentence makes the first object count twice
    dup = T.parse_answer_objects(
        "Sure. There is a car at (1,2). There is a car at (3,4).", with_future=False
    )
    assert [o.location for o in dup] == [(1.0, 2.0), (1.0, 2.0)]
    assert T.parse_answer_objects(None, with_future=True) == []


def test_parse_bracket_points_stops_at_the_first_bad_group() -> None:
    assert T.parse_bracket_points("There is a car at (1,2). There is a car at (3,4). ") == [
        (1.0, 2.0),
        (3.0, 4.0),
    ]
    assert T.parse_bracket_points("at (1,2) then (a,b) then (5,6)") == [(1.0, 2.0)]
    assert T.parse_bracket_points("(1,2,3) (4,5)") == []
    assert T.parse_bracket_points(7) == []


def test_parse_speed_steering_order_and_defaults() -> None:
    assert T.parse_speed_steering(T.answer_nq8(3, 3)) == (3, 3)  # "very slow" before "slow"
    assert T.parse_speed_steering(T.answer_nq8(2, 0)) == (2, 0)
    assert T.parse_speed_steering(T.answer_nq8(0, 4)) == (0, 4)
    assert T.parse_speed_steering("gibberish") == (4, 2)  # default stop, straight
    assert T.parse_speed_steering(None) == (4, 2)


def test_nq6_rule_and_existence() -> None:
    notable, plain = "CAV_1 is a notable object. ", "CAV_1 is a not notable object. "
    assert T.nq6_is_correct(plain, plain) and T.nq6_is_correct(notable, notable)
    assert not T.nq6_is_correct(plain, notable) and not T.nq6_is_correct(notable, plain)
    assert not T.nq6_is_correct(plain, None) and not T.nq6_is_correct(notable, "no idea")
    assert T.nq6_is_correct(notable, plain + notable)  # official substring rule
    assert T.mentions_object("There is a car at (1,1). ") and T.mentions_object("CAV_1 is at")
    assert not T.mentions_object("There is no notable object.") and not T.mentions_object(None)
    assert T.asserts_object("There is a car at (1,1). ")
    assert not T.asserts_object("There is no notable object.")
    assert not T.asserts_object(None)


def test_parse_trajectory_pads_with_zeros() -> None:
    traj, ok = T.parse_trajectory("The suggested future trajectory is [(1,2),(3,4)].")
    assert not ok
    assert T.parse_trajectory("[(1,2),(x,4),(5,6),(7,8),(9,9),(1,1)]")[0][2].tolist() == [0, 0]
    np.testing.assert_array_equal(traj, [[1, 2], [3, 4], [0, 0], [0, 0], [0, 0], [0, 0]])
    traj, ok = T.parse_trajectory(T.answer_nq9([(i, -i) for i in range(6)]))
    assert ok and traj[5].tolist() == [5.0, -5.0]


def test_format_number_matches_numpy_on_many_values():
    import random

    import numpy as np

    from gmark_rdf.qa.text import format_number

    rng = random.Random(0)
    values = [rng.uniform(-200, 200) for _ in range(20000)]
    values += [k / 20 for k in range(-4000, 4000)] + [-0.0, 0.0, -0.04, 1e-9, -1e-9, 123456.75]
    for v in values:
        assert format_number(v) == str(np.float64(np.round(np.float64(v), 1))), v


def test_round_float32_rounds_in_float32_like_numpy_scalars():
    import numpy as np

    from gmark_rdf.qa.text import format_number, round_float32

    # float32(-19.15) * 10 is exactly -191.5 in float32 (half to even: -192), -191.4999961 in
    # float64: the official generator holds CAV locations as float32 scalars and prints -19.2.
    v = float(np.float32(-19.15))
    assert format_number(v) == "-19.1"
    assert format_number(round_float32(v)) == "-19.2"
    assert format_number(round_float32(-1.5258789e-05)) == "-0.0"
    rng = np.random.default_rng(0)
    values = [*rng.uniform(-120, 120, 20000).astype(np.float32).tolist(), -0.0, 0.0, -4e-6]
    for x in values:
        assert format_number(round_float32(x)) == str(np.round(np.float32(x), 1)), x
