"""Tracked hypotheses shared by the what-if edits of one scene: the KG they give is the KG built
afresh, bit for bit, and they never serve a scene with other observations."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gmark_rdf.kg import KGConfig, build_kg
from gmark_rdf.kg.config import TemporalConfig
from gmark_rdf.kg.model import EnrichedKG
from gmark_rdf.kg.pipeline import track_hypotheses, track_hypotheses_once
from gmark_rdf.scene import parse_scene
from gmark_rdf.scene.edit import with_agent_state, without_observations
from tests.conftest import moving_scene


def assert_same_kg(a: EnrichedKG, b: EnrichedKG) -> None:
    """Every array of the two KGs equal (NaN where NaN), stage inputs included."""

    def same(x: object, y: object, name: str) -> None:
        if isinstance(x, np.ndarray):
            assert isinstance(y, np.ndarray) and x.dtype == y.dtype, name
            assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), name
        elif dataclasses.is_dataclass(x) and not isinstance(x, type):
            for f in dataclasses.fields(x):
                if f.name not in ("scene", "agents", "observations"):
                    same(getattr(x, f.name), getattr(y, f.name), f"{name}.{f.name}")
        elif isinstance(x, tuple):
            assert isinstance(y, tuple) and len(x) == len(y), name
            for k, (u, v) in enumerate(zip(x, y, strict=True)):
                same(u, v, f"{name}[{k}]")
        else:
            assert x == y, name

    same(a, b, "kg")


def _edits(scene):
    """The edits a question makes: the asker elsewhere, with another plan, or both."""
    cav = scene.agents[-1].agent_id
    return [
        with_agent_state(scene, "ego", xy=(0.4, -0.3)),
        with_agent_state(scene, cav, plan=[[5.0, 0.5], [10.0, 1.5]], plan_dt_s=0.5),
        with_agent_state(scene, cav, xy=(2.0, 1.0), plan=[[3.0, 1.0]]),
    ]


@pytest.mark.parametrize("seed", range(12))
def test_the_kg_of_an_edit_from_shared_tracks_is_the_kg_built_afresh(seed):
    scene = parse_scene(moving_scene(seed))
    tracked = track_hypotheses(scene)
    for edited in [scene, *_edits(scene)]:
        assert_same_kg(build_kg(edited, tracked=tracked), build_kg(edited))


def test_the_edits_change_the_kg_the_shared_tracks_do_not_cover():
    """What the shared work leaves out (the agents' poses) does change the KG: the check above
    compares KGs that differ from the unedited scene's."""
    scene = parse_scene(moving_scene(3))
    edited = with_agent_state(scene, "ego", xy=(3.0, -2.0))
    tracked = track_hypotheses(scene)
    a, b = build_kg(scene, tracked=tracked), build_kg(edited, tracked=tracked)
    assert not np.array_equal(a.distance_m, b.distance_m)
    assert b.temporal is a.temporal and b.hypotheses is a.hypotheses


def test_shared_tracks_never_serve_another_scene():
    raw = moving_scene(4)
    scene = parse_scene(raw)
    tracked = track_hypotheses(scene)
    kg = build_kg(scene)
    dropped = next(iter(kg.evidence.observations)).obs_id
    others = {
        "the same JSON parsed again": parse_scene(raw),
        "an observation dropped": without_observations(scene, {dropped}),
        "another history": dataclasses.replace(scene, history=scene.history[1:]),
        "another scene": parse_scene(moving_scene(5)),
    }
    for what, other in others.items():
        with pytest.raises(ValueError, match="other observations"):
            build_kg(other, tracked=tracked)
        assert what  # each case raised
    with pytest.raises(ValueError, match="another association or temporal config"):
        build_kg(scene, KGConfig(temporal=TemporalConfig(fit_points=2)), tracked=tracked)


def test_tracks_are_computed_once_per_scene_object_and_never_for_a_copy():
    scene = parse_scene(moving_scene(6))
    once = track_hypotheses_once(scene)
    assert track_hypotheses_once(scene) is once
    edited = with_agent_state(scene, "ego", xy=(1.0, 0.0))
    assert track_hypotheses_once(edited) is not once  # an edit is another object
    other = KGConfig(temporal=TemporalConfig(fit_points=2))
    assert track_hypotheses_once(scene, other) is not once
    assert track_hypotheses_once(scene, other).temporal == other.temporal
    assert_same_kg(build_kg(edited, tracked=once), build_kg(edited))


def test_shared_tracks_are_read_only():
    """One KG's consumer cannot write into the arrays every other view of the scene shares."""
    tracked = track_hypotheses(parse_scene(moving_scene(2)))
    with pytest.raises(ValueError, match="read-only"):
        tracked.hypotheses.xy[0, 0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        tracked.links.track_xy[0][...] = 0.0
    with pytest.raises(ValueError, match="read-only"):
        tracked.links.frames[-1].predecessor[0] = 3
