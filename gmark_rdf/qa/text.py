"""Text of V2V-GoT-QA: numbers, points, trajectories, answer templates, questions, parsers.

BENCHMARK.md §3-5. Everything here is pure string work; geometry lives in ``gmark_rdf.bench``.

Numbers: one decimal, round-half-even of the float64 value as numpy does it
(``np.round(np.float64(v), 1)``, which is what the official generator's ``str(round(v, 1))`` on a
numpy scalar runs), printed like numpy's ``str(float64)`` (``8.6``, ``-75.7``; ``-0.0`` is kept).
Points ``(x,y)`` with no space; trajectories ``[(x,y),(x,y),...]``.
Every object sentence ends with one space; empty answers have no trailing space.

Formatting functions (``answer_nq1`` … ``answer_nq9``, ``question_*``) build the exact strings;
parsing functions (``parse_answer_objects``, ``parse_bracket_points``, ``parse_trajectory``,
``parse_speed_steering``, ``nq6_is_correct``, ``mentions_object``, ``asserts_object``) follow the
official evaluator and never raise: malformed text yields empty or default values, which the
metrics count as the spec prescribes.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

# --- vocabularies (indices are the official ones) -----------------------------------------------

ACTION_CLASSES: tuple[str, ...] = (
    "moving forward",
    "turning left",
    "turning right",
    "staying at the same location",
)
SPEED_CLASSES: tuple[str, ...] = ("fast", "moderate", "slow", "very slow", "stop")
STEERING_CLASSES: tuple[str, ...] = ("left", "slightly left", "straight", "slightly right", "right")
CAV_NAMES: dict[str, str] = {"ego": "CAV_EGO", "1": "CAV_1"}

# --- numbers, points, trajectories --------------------------------------------------------------


def format_number(value: float) -> str:
    """One decimal, round-half-even (numpy semantics on the float64 value), numpy ``str``.

    ``np.round(x, 1)`` is ``rint(x * 10) / 10``; Python's ``round`` of a float with no digits is
    the same round-half-even ``rint``, and ``repr`` of a float64 prints as numpy's ``str``. Done in
    plain Python because it runs for every number of every answer; ``-0.0`` keeps its sign.
    """
    x = float(value)
    rounded = round(x * 10.0) / 10.0
    if rounded == 0.0:
        rounded = math.copysign(0.0, x)
    return repr(rounded)


def round_float32(value: float) -> float:
    """``round(np.float32(value), 1)`` as a Python float: how the official generator rounds a
    number it holds as a float32 scalar (CAV locations, NQ2 box centres) — ``value * 10``,
    ``rint`` and ``/ 10`` in float32 arithmetic, the sign of a zero kept. ``format_number`` of the
    result prints what ``str`` of that float32 prints (the nearest one-decimal number); it differs
    from float64 rounding only where ``value * 10`` rounds to a half in float32."""
    return float(np.round(np.float32(value), 1))


def format_point(x: float, y: float) -> str:
    return f"({format_number(x)},{format_number(y)})"


def format_trajectory(points: Iterable[Sequence[float]]) -> str:
    return "[" + ",".join(format_point(p[0], p[1]) for p in points) + "]"


WAYPOINT_INDICES_6: tuple[int, ...] = (4, 9, 14, 19, 24, 29)
WAYPOINT_INDICES_1: tuple[int, ...] = (29,)


def format_future(traj_30: Sequence[Sequence[float]] | np.ndarray, num_waypoints: int) -> str:
    """Six waypoints (k = 5, 10, …, 30) or one (k = 30) of a 30-step future, as a trajectory."""
    if num_waypoints == 6:
        idx = WAYPOINT_INDICES_6
    elif num_waypoints == 1:
        idx = WAYPOINT_INDICES_1
    else:
        raise ValueError(f"num_waypoints must be 1 or 6, got {num_waypoints}")
    return format_trajectory(traj_30[i] for i in idx)


# --- answer templates ---------------------------------------------------------------------------


def _object_sentences(template: str, points: Sequence[Sequence[float]], empty: str) -> str:
    if not points:
        return empty
    return "".join(template.format(loc=format_point(p[0], p[1])) for p in points)


def answer_nq1(points: Sequence[Sequence[float]]) -> str:
    """Notable objects visible to the asker near its planned trajectory."""
    return _object_sentences(
        "There is a car at {loc} visible to you. ",
        points,
        "There is no notable object visible to you.",
    )


def answer_nq2(points: Sequence[Sequence[float]]) -> str:
    """Objects obstructing the asker's view."""
    return _object_sentences(
        "There is a car at {loc} obstructing your view. ",
        points,
        "There is no object obstructing your view.",
    )


def answer_nq3(points: Sequence[Sequence[float]]) -> str:
    """Notable objects invisible to the asker near its planned trajectory."""
    return _object_sentences(
        "There is a car at {loc} invisible to you. ",
        points,
        "There is no notable object invisible to you.",
    )


def answer_nq4(points: Sequence[Sequence[float]]) -> str:
    """Objects the asker must be aware of."""
    return _object_sentences("There is a car at {loc}. ", points, "There is no notable object.")


@dataclass(frozen=True, slots=True, kw_only=True)
class MovingObject:
    """One object of an NQ5/NQ7 answer: current BEV location, action index, 1-waypoint future."""

    location: tuple[float, float]
    action: int
    future: tuple[float, float]

    def __post_init__(self) -> None:
        if not 0 <= self.action < len(ACTION_CLASSES):
            raise ValueError(f"action must be an index into ACTION_CLASSES, got {self.action}")


def sentence_moving_object(obj: MovingObject) -> str:
    loc = format_point(*obj.location)
    return (
        f"There is a car at {loc} {ACTION_CLASSES[obj.action]}. "
        f"The predicted future trajectory is {format_trajectory([obj.future])}. "
    )


def answer_nq5(objects: Sequence[MovingObject]) -> str:
    """Where the notable objects move (prediction by observation)."""
    if not objects:
        return "There is no notable object."
    return "".join(sentence_moving_object(o) for o in objects)


def answer_nq7(objects: Sequence[MovingObject]) -> str:
    """Where the notable objects move (prediction, NQ5 and NQ6 merged); same template as NQ5."""
    return answer_nq5(objects)


def answer_nq6(
    *,
    other_cav: str,
    location: tuple[float, float],
    action: int,
    future: tuple[float, float],
    is_notable: bool,
) -> str:
    """The other CAV's location, action and planned (1-waypoint) future, and its notability."""
    name = CAV_NAMES[other_cav]
    text = (
        f"{name} is at {format_point(*location)} {ACTION_CLASSES[action]}. "
        f"Its planned future trajectory is {format_trajectory([future])}. "
    )
    if is_notable:
        text += (
            f"{name} is a notable object. "
            "Its planned future trajectory is its predicted future trajectory. "
        )
    else:
        text += f"{name} is a not notable object. "
    return text


#: NQ6 where the asker is the only CAV (not a benchmark case: V2V-GoT-QA samples have two)
NQ6_NO_OTHER_CAV = "There is no other CAV."


def answer_nq8(speed_idx: int, steering_idx: int) -> str:
    return (
        f"The suggested speed setting is: {SPEED_CLASSES[speed_idx]}. "
        f"The suggested steering setting is: {STEERING_CLASSES[steering_idx]}."
    )


def answer_nq9(waypoints: Sequence[Sequence[float]]) -> str:
    """Six waypoints (already selected) of the suggested trajectory, CAV_EGO frame."""
    return f"The suggested future trajectory is {format_trajectory(waypoints)}."


# --- questions ----------------------------------------------------------------------------------


def question_prefix(asker: str, location: tuple[float, float]) -> str:
    return f"I am {CAV_NAMES[asker]} at {format_point(*location)}. "


QUESTION_BODY_NQ1 = (
    "What are the notable objects visible to me near my planned future trajectory {te6}? "
)
QUESTION_BODY_NQ2 = "What objects might obstruct my view?"
QUESTION_BODY_NQ3 = (
    "What are the notable objects invisible to me near my planned future trajectory {te6}? "
)
QUESTION_BODY_NQ4 = (
    "Is there anything I need to be aware of if my planned future trajectory is {te6}? "
)
QUESTION_BODY_NQ5 = (
    "Where might those notable objects move in the future "
    "if my planned future trajectory is {te6}? "
)
QUESTION_BODY_NQ6 = (
    "Where might other CAVs move in the future given their planned future trajectories? "
)
QUESTION_BODY_NQ8 = (
    "What are the suggested speed and steering settings to avoid collision with nearby objects? "
)
QUESTION_BODY_NQ9 = (
    "What is the suggested future trajectory to avoid collision with nearby objects? "
)

QUESTION_BODIES: dict[int, str] = {
    1: QUESTION_BODY_NQ1,
    2: QUESTION_BODY_NQ2,
    3: QUESTION_BODY_NQ3,
    4: QUESTION_BODY_NQ4,
    5: QUESTION_BODY_NQ5,
    6: QUESTION_BODY_NQ6,
    7: QUESTION_BODY_NQ5,
    8: QUESTION_BODY_NQ8,
    9: QUESTION_BODY_NQ9,
}

CONTEXT_MARKER = "Context: "
# Parent phrases of the graph-of-thoughts context (official temp-QA generator).
CONTEXT_PHRASE_NQ3 = "What objects might obstruct my view? "
CONTEXT_PHRASE_NQ4 = "Is there anything I need to be aware of given my planned future trajectory? "
CONTEXT_PHRASE_NQ5 = CONTEXT_PHRASE_NQ4
CONTEXT_PHRASE_NQ6 = (
    "{name} is at {loc}. Its planned future trajectory is {te6}. Notable object context: "
)
CONTEXT_PHRASE_NQ7 = ""
CONTEXT_PHRASE_NQ8 = QUESTION_BODY_NQ5
CONTEXT_PHRASE_NQ9 = QUESTION_BODY_NQ8


def question_text(node: int, *, asker: str, location: tuple[float, float], te6: str) -> str:
    """Question without context: prefix plus the node's body (``te6`` = asker TE, 6 waypoints)."""
    return question_prefix(asker, location) + QUESTION_BODIES[node].format(te6=te6)


_NODE_SIGNATURES: tuple[tuple[int, str], ...] = (
    (6, "Where might other CAVs move"),
    (9, "What is the suggested future trajectory"),
    (8, "What are the suggested speed and steering"),
    (2, "What objects might obstruct my view?"),
    (1, "notable objects visible to me"),
    (3, "notable objects invisible to me"),
    (4, "Is there anything I need to be aware of if"),
)


def infer_node(question: str) -> int | None:
    """Node (1..9) of a question from its body; NQ5 and NQ7 share a body: NQ7's context has the
    NQ6 sentence (``is a notable object`` / ``is a not notable object``), NQ5's does not."""
    body = question.split(CONTEXT_MARKER, 1)[0]
    for node, sig in _NODE_SIGNATURES:
        if sig in body:
            return node
    if "Where might those notable objects move" in body:
        ctx = question.split(CONTEXT_MARKER, 1)[1] if CONTEXT_MARKER in question else ""
        return 7 if ("is a not notable object" in ctx or "is a notable object" in ctx) else 5
    return None


# --- parsers (never raise) ----------------------------------------------------------------------
# The answer parsers mirror the official evaluator (LLaVA/scripts/eval_v2v4real_3d_grounding.py:
# parse_box_parameters, parse_multiple_box_parameters, parse_notable_object_prediction_answer,
# parse_planned_future_trajectory, parse_suggested_speed_steering_idx), index arithmetic included,
# so any system's text is read exactly as the published numbers were.

_NUM = r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?"
_POINT_RE = re.compile(rf"\(\s*({_NUM})\s*,\s*({_NUM})\s*\)")


def parse_points(text: object, max_points: int | None = 3) -> list[tuple[float, float]]:
    """Every well-formed ``(x,y)`` in reading order, at most ``max_points`` (a lenient reader used
    for question prefixes; answers go through the official-style parsers below)."""
    if not isinstance(text, str):
        return []
    pts: list[tuple[float, float]] = []
    for m in _POINT_RE.finditer(text):
        pts.append((float(m.group(1)), float(m.group(2))))
        if max_points is not None and len(pts) >= max_points:
            break
    return pts


def _bracket_pair(text: str) -> tuple[float, float] | None:
    """Official ``parse_box_parameters(text, simplified=True)``: the first ``[a, b]``."""
    s, e = text.find("["), text.find("]")
    if s == -1 or e == -1 or s > e:
        return None
    parts = text[s + 1 : e].strip().split(",")
    if len(parts) != 2:
        return None
    try:
        x, y = float(parts[0].strip()), float(parts[1].strip())
    except ValueError:
        return None
    return (x, y) if np.isfinite(x) and np.isfinite(y) else None


def parse_bracket_points(text: object, max_points: int = 3) -> list[tuple[float, float]]:
    """Official ``parse_multiple_box_parameters`` on the text with ``()`` read as ``[]``:
    successive bracket groups from the first one, stopping at the first malformed group."""
    if not isinstance(text, str):
        return []
    t = text.replace("(", "[").replace(")", "]")
    remaining = t[t.find("[") :]
    pts: list[tuple[float, float]] = []
    for _ in range(max_points):
        p = _bracket_pair(remaining)
        if p is None:
            break
        pts.append(p)
        remaining = remaining[remaining.find("]") + 1 :]
    return pts


def parse_trajectory(text: object, num_waypoints: int = 6) -> tuple[np.ndarray, bool]:
    """Official ``parse_planned_future_trajectory``: points inside the first ``[...]``;
    (num_waypoints, 2) with (0, 0) for every missing point, and whether all parsed."""
    out = np.zeros((num_waypoints, 2), dtype=np.float64)
    if not isinstance(text, str):
        return out, False
    inner = text[text.find("[") + 1 : text.find("]")]
    pts = parse_bracket_points(inner, num_waypoints)
    if pts:
        out[: len(pts)] = np.asarray(pts, dtype=np.float64)
    return out, len(pts) == num_waypoints


@dataclass(frozen=True, slots=True, kw_only=True)
class ParsedObject:
    """One object read from an NQ1/2/3/5/7 answer (official parser)."""

    location: tuple[float, float]
    action: int
    future: tuple[float, float]


def parse_answer_objects(
    text: object, *, with_future: bool, max_objects: int = 3
) -> list[ParsedObject]:
    """Official ``parse_notable_object_prediction_answer``: as many objects as ``There is a``
    occurrences (at most 3); location = the next ``(x,y)``; action = the last action phrase
    before the next ``There`` (default 0, "moving forward"); future = the first point of the next
    ``[...]`` (the location itself when that does not parse). Stops at the first bad location."""
    if not isinstance(text, str):
        return []
    n = min(text.count("There is a"), max_objects)
    out: list[ParsedObject] = []
    start = 0
    for _ in range(n):
        o, c = text.find("(", start), text.find(")", start)
        loc = _bracket_pair("[" + text[o + 1 : c] + "]")
        if loc is None:
            break
        segment = text[c : text.find("There", c)]
        action = 0
        for k, name in enumerate(ACTION_CLASSES):
            if name in segment:
                action = k
        future = loc
        if with_future:
            traj, ok = parse_trajectory(text[c + 1 :], 1)
            if ok:
                future = (float(traj[0, 0]), float(traj[0, 1]))
        out.append(ParsedObject(location=loc, action=action, future=future))
        start = text.find("There is a", start + 1)
    return out


def mentions_object(text: object) -> bool:
    """Official NQ1/2/3/5/7 existence rule: ``There is a`` or ``CAV_`` in the text."""
    return isinstance(text, str) and ("There is a" in text or "CAV_" in text)


def asserts_object(text: object) -> bool:
    """Official NQ4 existence rule: an answer asserts an object iff it lacks ``There is no``."""
    return isinstance(text, str) and "There is no" not in text


def nq6_is_correct(reference: str, output: object) -> bool:
    """Official NQ6 rule: both say ``not notable``, or both say ``is a notable``."""
    if not isinstance(output, str):
        return False
    return ("not notable" in reference and "not notable" in output) or (
        "is a notable" in reference and "is a notable" in output
    )


_SPEED_ORDER: tuple[str, ...] = ("fast", "moderate", "very slow", "slow", "stop")
_STEER_ORDER: tuple[str, ...] = ("straight", "slightly left", "slightly right", "left", "right")


def parse_speed_steering(text: object) -> tuple[int, int]:
    """(speed index, steering index): the first class found in the official order; defaults stop
    and straight when none is found."""
    s = text if isinstance(text, str) else ""
    speed = next((SPEED_CLASSES.index(c) for c in _SPEED_ORDER if c in s), 4)
    steer = next((STEERING_CLASSES.index(c) for c in _STEER_ORDER if c in s), 2)
    return speed, steer
