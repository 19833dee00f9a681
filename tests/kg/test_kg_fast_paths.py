"""The small-scene fast paths of the KG stages give exactly what the general paths give.

Small scenes compare all pairs directly where large ones use a k-d tree, occlusion is tested
only on the (hypothesis, agent) pairs that need it, and few shadow tests run as a Python loop
instead of on arrays; each check forces one path and then the other (or recomputes the
reference rule) on the same random scenes and wants equal arrays.
"""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from gmark_rdf.kg import AssociationConfig, associate, build_kg, build_local_evidence
from gmark_rdf.kg.geometry import (
    compute_box_corners,
    compute_points_in_boxes,
    compute_polyline_distance,
    compute_polylines_distance,
    compute_shadowing,
)
from gmark_rdf.kg.model import EnrichedKG, Visibility
from gmark_rdf.scene import parse_scene
from gmark_rdf.scene.model import AGENT_BODY_SIZE_M
from tests.conftest import agent, obs, random_scene, scene

# the modules, not the functions of the same name that gmark_rdf.kg re-exports
enrich_module = importlib.import_module("gmark_rdf.kg.enrich")
associate_module = importlib.import_module("gmark_rdf.kg.associate")

SCENES = [(seed, 1 + seed % 4, 5 + 3 * seed) for seed in range(12)]


def _scene(seed: int, n_agents: int, n_objects: int):
    return parse_scene(random_scene(seed, n_agents, n_objects, p_detect=0.8, span_m=(-30, 60)))


@pytest.mark.parametrize(("seed", "n_agents", "n_objects"), SCENES)
def test_class_conflict_brute_force_equals_kd_tree(monkeypatch, seed, n_agents, n_objects):
    scene = _scene(seed, n_agents, n_objects)
    monkeypatch.setattr(enrich_module, "BRUTE_FORCE_PAIRS", 0)
    tree = build_kg(scene)
    monkeypatch.setattr(enrich_module, "BRUTE_FORCE_PAIRS", 10**9)
    brute = build_kg(scene)
    np.testing.assert_array_equal(brute.class_conflict, tree.class_conflict)
    np.testing.assert_array_equal(brute.disagreement, tree.disagreement)


@pytest.mark.parametrize(("seed", "n_agents", "n_objects"), SCENES)
def test_occlusion_of_tested_pairs_equals_the_full_shadow_rule(seed, n_agents, n_objects):
    """vis / occluder recomputed with the (A, T, O) shadow array over every pair."""
    scene = _scene(seed, n_agents, n_objects)
    kg = build_kg(scene)
    ev, h = build_local_evidence(scene), kg.hypotheses
    n_h, n_a = len(h), len(ev.agents)
    pos = np.array([(a.pose.x_m, a.pose.y_m) for a in ev.agents])
    centres = np.vstack([h.xy, pos])
    length = np.concatenate([h.size_m[:, 0], np.full(n_a, AGENT_BODY_SIZE_M[0])])
    width = np.concatenate([h.size_m[:, 1], np.full(n_a, AGENT_BODY_SIZE_M[1])])
    heading = np.concatenate([h.yaw_rad, [a.pose.yaw_rad for a in ev.agents]])
    corners = compute_box_corners(centres, length, width, heading)
    blockers = ~compute_points_in_boxes(pos, centres, length, width, heading, margin_m=0.5)
    blockers[np.arange(n_a), n_h + np.arange(n_a)] = False
    blockers[:, :n_h] &= (kg.distance_m >= 2.0).T
    shadow = compute_shadowing(pos, corners, centres, h.xy, blockers)
    shadow[:, np.arange(n_h), np.arange(n_h)] = np.inf
    ranges = np.array([a.sensor_range_m for a in ev.agents])
    tested = ~kg.supported_by & (kg.distance_m <= ranges)
    hidden = np.isfinite(shadow.min(axis=2)).T & tested
    labels = np.concatenate([np.arange(n_h), -2 - np.arange(n_a)])
    expected = np.where(kg.supported_by, Visibility.VISIBLE, Visibility.UNCERTAIN)
    expected[hidden] = Visibility.OCCLUDED
    occluder = np.full((n_h, n_a), -1)
    occluder[hidden] = labels[np.argmin(shadow, axis=2).T[hidden]]
    np.testing.assert_array_equal(kg.visibility, expected)
    np.testing.assert_array_equal(kg.occluder, occluder)


@pytest.mark.parametrize(("seed", "n_agents", "n_objects"), SCENES)
def test_gating_brute_force_equals_kd_tree(monkeypatch, seed, n_agents, n_objects):
    scene = _scene(seed, n_agents, n_objects)
    ev = build_local_evidence(scene)
    monkeypatch.setattr(associate_module, "BRUTE_FORCE_OBSERVATIONS", 0)
    tree_pairs, tree_alpha = associate_module.compute_gated_pairs(ev, AssociationConfig())
    tree = associate(ev)
    monkeypatch.setattr(associate_module, "BRUTE_FORCE_OBSERVATIONS", 10**9)
    brute_pairs, brute_alpha = associate_module.compute_gated_pairs(ev, AssociationConfig())
    brute = associate(ev)
    np.testing.assert_array_equal(brute_pairs, tree_pairs)
    np.testing.assert_array_equal(brute_alpha, tree_alpha)
    assert brute.support == tree.support
    np.testing.assert_array_equal(brute.xy, tree.xy)


def test_gated_pairs_come_in_observation_order():
    ev = build_local_evidence(_scene(7, 3, 30))
    pairs, _ = associate_module.compute_gated_pairs(ev, AssociationConfig())
    assert len(pairs) > 1
    assert (pairs[:, 0] < pairs[:, 1]).all()
    assert (np.lexsort((pairs[:, 1], pairs[:, 0])) == np.arange(len(pairs))).all()


def test_several_polylines_at_once_equal_one_at_a_time():
    rng = np.random.default_rng(4)
    points = rng.normal(size=(30, 2)) * 20
    # ragged: the shorter polylines are padded inside compute_polylines_distance
    polylines = [np.cumsum(rng.normal(size=(k, 2)) * 5, axis=0) for k in (2, 7, 4)]
    polylines[1][3] = polylines[1][2]  # a zero-length segment
    d, along = compute_polylines_distance(points, polylines)
    assert d.shape == along.shape == (30, 3)
    for m, poly in enumerate(polylines):
        one_d, one_along = compute_polyline_distance(points, poly)
        np.testing.assert_array_equal(d[:, m], one_d)
        np.testing.assert_array_equal(along[:, m], one_along)


@pytest.mark.parametrize("brute_force_below", [0, 10**9])
def test_affinity_ties_fall_back_to_observation_order(monkeypatch, brute_force_below):
    # p1 and p2 are exactly as close to e1 (same affinity); the pair with p1 comes first
    raw = scene(
        [
            agent("ego", "ego", observations=[obs("e1", 10.0, 0.0)]),
            agent("p", observations=[obs("p1", 11.0, 0.0), obs("p2", 9.0, 0.0)]),
        ]
    )
    monkeypatch.setattr(associate_module, "BRUTE_FORCE_OBSERVATIONS", brute_force_below)
    hyps = associate(build_local_evidence(parse_scene(raw)))
    assert hyps.support == ((0, 1), (2,))


def _varied_scene(seed: int):
    """A random scene with box sizes, headings, agent headings and sensor ranges of its own, so
    that boxes of every shape occlude one another from every side."""
    rng = np.random.default_rng(seed)
    raw = random_scene(seed, 1 + seed % 5, 4 + (7 * seed) % 40, p_detect=0.8, span_m=(-30, 60))
    for a in raw["agents"]:
        if a["role"] != "ego":
            a["pose"]["yaw_rad"] = float(rng.uniform(-3.1, 3.1))
        a["sensor_range_m"] = float(rng.uniform(25.0, 100.0))
        for o in a["observations"]:
            o["yaw_rad"] = float(rng.uniform(-3.1, 3.1))
            o["length_m"] = float(rng.uniform(0.5, 12.0))
            o["width_m"] = float(rng.uniform(0.5, 3.0))
    return parse_scene(raw)


# the stage inputs (evidence, hypotheses, temporal links) are made before the shadow test
KG_FIELDS = [
    f for f in EnrichedKG.__dataclass_fields__
    if f not in ("evidence", "hypotheses", "temporal", "association")
]


@pytest.mark.parametrize("seed", range(60))
def test_shadow_loop_and_array_paths_give_identical_kgs(monkeypatch, seed):
    """Below LOOP_SHADOW_TESTS the shadow test runs over lists, above it over arrays: forcing
    each on the same scene gives the same KG, field by field, bit for bit."""
    scene = _varied_scene(seed)
    monkeypatch.setattr(enrich_module, "LOOP_SHADOW_TESTS", 0)
    array = build_kg(scene)
    monkeypatch.setattr(enrich_module, "LOOP_SHADOW_TESTS", 10**9)
    loop = build_kg(scene)
    for name in KG_FIELDS:
        a, b = getattr(array, name), getattr(loop, name)
        if isinstance(a, tuple):
            assert len(a) == len(b) and all(map(np.array_equal, a, b)), name
        else:
            assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), name


def test_the_varied_scenes_exercise_both_shadow_paths_and_occlusion():
    kgs = [build_kg(_varied_scene(seed)) for seed in range(60)]
    occluded = [int((kg.visibility == Visibility.OCCLUDED).sum()) for kg in kgs]
    assert sum(n > 0 for n in occluded) >= 30
    tests = [int((~kg.supported_by).sum()) * (len(kg) + len(kg.agents)) for kg in kgs]
    assert min(tests) <= enrich_module.LOOP_SHADOW_TESTS < max(tests)
