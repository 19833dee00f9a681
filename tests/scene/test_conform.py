"""The compiled scene check says yes only where the reference validator does, and leaves every
problem message what the reference path makes it."""

from __future__ import annotations

import copy
import random
from typing import Any

import pytest
from jsonschema import Draft202012Validator

from gmark_rdf.scene import parse as scene_parse
from gmark_rdf.scene.conform import compile_conformance
from gmark_rdf.scene.random import random_scene
from gmark_rdf.scene.schema import SCENE_SCHEMA

CONFORMS = compile_conformance(SCENE_SCHEMA)
REFERENCE = Draft202012Validator(SCENE_SCHEMA)
ODD_VALUES: list[Any] = [
    float("nan"), float("inf"), -float("inf"), 10**400, -(10**400), True, False, None, 0, 1,
    1.0, -1.5, 2.5, 1e308, "", "car", "ego", "x" * 300, "bad\ud800", "line\n", [], [1.0],
    [1.0, 2.0], [1.0, 2.0, 3.0], ["a"], {}, {"x_m": 1.0}, (1.0, 2.0),
]


def _leaves(value: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Paths to every value in a decoded JSON document (containers included)."""
    out = [path]
    if isinstance(value, dict):
        for k, v in value.items():
            out += _leaves(v, (*path, k))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            out += _leaves(v, (*path, i))
    return out


def _mutated(raw: dict[str, Any], rng: random.Random) -> dict[str, Any]:
    """``raw`` with one or two values nudged, replaced, removed or given an unknown sibling."""
    doc = copy.deepcopy(raw)
    for _ in range(rng.choice([1, 1, 2])):
        path = rng.choice(_leaves(doc)[1:])
        parent: Any = doc
        for p in path[:-1]:
            parent = parent[p]
        action = rng.random()
        if type(parent[path[-1]]) is float and action < 0.4:
            parent[path[-1]] += rng.choice([0.5, -0.5, 1e3])
        elif action < 0.7:
            parent[path[-1]] = copy.deepcopy(rng.choice(ODD_VALUES))
        elif action < 0.85 and isinstance(parent, dict):
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent[rng.choice(["extra", "\ud800", "X_m"])] = 1.0
    return doc


def _reference_accepts(raw: Any) -> bool:
    return not list(scene_parse._unplain_values(raw, [])) and REFERENCE.is_valid(raw)


def _scenes() -> list[dict[str, Any]]:
    from tests.conftest import load_example

    scenes = [load_example(), *(random_scene(seed, n_agents=1 + seed % 3) for seed in range(6))]
    with_history = copy.deepcopy(scenes[1])
    with_history["history"] = [{**copy.deepcopy(scenes[1]), "timestamp_s": 9.5}]
    del with_history["history"][0]["version"]
    return [*scenes, with_history]


def test_valid_scenes_conform() -> None:
    assert all(CONFORMS(raw) and _reference_accepts(raw) for raw in _scenes())


@pytest.mark.parametrize("seed", range(4))
def test_a_yes_is_the_reference_validators_yes(seed: int) -> None:
    """Random edits of valid scenes (odd values, missing and unknown fields): wherever the
    compiled check says yes, the reference validator and the finite-number check do too; the
    edits make both answers often."""
    rng = random.Random(seed)
    answers = []
    for raw in _scenes():
        for _ in range(60):
            doc = _mutated(raw, rng)
            yes = CONFORMS(doc)
            answers.append(yes)
            if yes:
                assert _reference_accepts(doc), doc
    assert 0.1 < sum(answers) / len(answers) < 0.9


def test_problems_are_those_of_the_reference_path(monkeypatch: pytest.MonkeyPatch) -> None:
    """check_scene_json gives, for valid and invalid scenes alike, the problems it gives with the
    compiled check switched off."""
    rng = random.Random(7)
    docs = [_mutated(raw, rng) for raw in _scenes() for _ in range(25)] + _scenes()
    fast = [scene_parse.check_scene_json(d) for d in docs]
    monkeypatch.setattr(scene_parse, "_conforms", lambda: lambda raw: False)
    assert fast == [scene_parse.check_scene_json(d) for d in docs]
    assert any(fast) and not all(fast)


@pytest.mark.parametrize(
    ("schema", "message"),
    [
        ({"type": "number", "oneOf": []}, "does not know the keyword"),
        ({"type": "object", "properties": {}}, "additionalProperties: false"),
        ({"type": "array"}, "an items schema"),
        ({"description": "anything"}, "state a type"),
        ({"type": "integer"}, "does not know the type"),
        ({"type": "string", "minimum": 0}, "one type per schema"),
        ({"enum": [1, 2]}, "enums of strings"),
    ],
)
def test_a_schema_it_cannot_check_fully_is_refused(schema: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        compile_conformance(schema)
