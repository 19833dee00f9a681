from dataclasses import replace

import numpy as np
import pytest

from gmark_rdf.errors import InputError, NotFoundError
from gmark_rdf.heads.objects import table_from_kg
from gmark_rdf.heads.retrieval import (
    TASKS,
    RetrievalConfig,
    answer_all_from_kg,
    answer_all_from_store,
    answer_from_kg,
    answer_from_store,
    answer_points,
)
from gmark_rdf.kg import build_kg
from gmark_rdf.pipeline import build_scene_graph
from gmark_rdf.rdf.store import OxigraphStore
from gmark_rdf.scene import parse_scene
from tests.conftest import agent, obs, random_scene, scene


def stored(raw):
    sg = build_scene_graph(raw)
    store = OxigraphStore()
    store.put_scene(sg.scene.scene_id, sg.text)
    return sg, store


@pytest.fixture
def road():
    # ego drives along +x; a car ahead it sees, a car hidden behind it that the partner reports,
    # one far off the path, one behind the ego
    return scene(
        [
            agent(
                "ego",
                "ego",
                planned_trajectory=[[10, 0], [20, 0], [30, 0], [40, 0]],
                observations=[obs("e1", 15.0, 0.3), obs("e2", -8.0, 0.0), obs("e3", 20.0, 25.0)],
            ),
            agent(
                "cav1",
                x=60.0,
                y=3.5,
                yaw=3.14159,
                planned_trajectory=[[50, 3.5], [40, 3.5]],
                observations=[obs("c1", 15.2, 0.1), obs("c2", 30.0, -0.4), obs("c3", 45.0, 3.0)],
            ),
        ],
        scene_id="road",
    )


def test_q1_to_q4_on_a_hand_made_scene(road):
    _sg, store = stored(road)
    ans = {t: answer_from_store(store, "road", t, "ego") for t in TASKS}
    # the car ahead, 15 m from the ego and 45 m from cav1, fused by precision: at the ego's box
    assert (
        ans["q4"].sentence == "There is a car at (15.0,0.3). There is a car at (30.0,-0.4). "
        "There is a car at (45.0,3.0). "
    )
    assert ans["q1"].sentence == "There is a car at (15.0,0.3) visible to you. "
    assert ans["q3"].sentence == (
        "There is a car at (30.0,-0.4) invisible to you. "
        "There is a car at (45.0,3.0) invisible to you. "
    )
    # the greedy sweep from the ego: the car behind it (8 m), the car ahead (15 m), then the
    # one off the path (32 m); the cars at 30 m and 45 m ahead are in the 15 m car's shadow
    assert ans["q2"].sentence == (
        "There is a car at (-8.0,0.0) obstructing your view. "
        "There is a car at (15.0,0.3) obstructing your view. "
        "There is a car at (20.0,25.0) obstructing your view. "
    )
    assert {a.semantics for a in ans.values()} == {"corrected"}
    first = ans["q1"].objects[0]
    assert first.supporting_agents == ("cav1", "ego")
    assert first.supporting_observations == ("c1", "e1")
    assert first.iri.endswith("/road/hyp/h0")
    assert ans["q3"].objects[0].visibility == "occluded"


def test_official_semantics_reproduce_the_label_quirks(road):
    sg, store = stored(road)
    official = RetrievalConfig(semantics="official")
    # Q2 looks from CAV_1's location (60, 3.5) for every asker: the car at 45 m first, then the
    # one at 30 m (just outside the first one's sector), the cars at 15 m and -8 m are shadowed
    q2 = answer_from_store(store, "road", "q2", "ego", official)
    assert [(round(o.x_m), round(o.y_m)) for o in q2.objects] == [(45, 3), (30, 0), (20, 25)]
    # "behind" is x < the asker's x along the ego's axis: CAV_1 drives toward -x, so every car
    # ahead of it is "behind" and it has nothing to be aware of
    assert answer_from_store(store, "road", "q4", "cav1", official).objects == ()
    assert answer_from_kg(sg.kg, "q4", "cav1", official).objects == ()
    assert answer_from_store(store, "road", "q4", "ego", official).sentence == (
        answer_from_store(store, "road", "q4", "ego").sentence
    )


def test_the_askers_own_body_seen_by_another_cav_is_notable_only_officially():
    # the ego reports CAV_1's body 0.2 m ahead of its LiDAR (x >= its x: not "behind")
    raw = scene(
        [
            agent("ego", "ego", observations=[obs("e1", -39.8, 3.4)]),
            agent("cav1", x=-40.0, y=3.5, planned_trajectory=[[-35, 3.5], [-30, 3.5]]),
        ],
        scene_id="body",
    )
    sg, store = stored(raw)
    official = RetrievalConfig(semantics="official")
    for cfg, expected in ((official, [(-39.8, 3.4)]), (RetrievalConfig(), [])):
        q3 = answer_from_store(store, "body", "q3", "cav1", cfg)
        assert [(o.x_m, o.y_m) for o in q3.objects] == expected
        assert answer_from_kg(sg.kg, "q3", "cav1", cfg) == q3


def test_an_object_at_another_cav_is_reported_at_that_cavs_location():
    # CAV_1 sees a car 1.5 m from the ego: the ego's body, which the asker's table places at the
    # ego's location (heads.objects.with_cav_bodies), so both semantics name it the ego
    raw = scene(
        [
            agent("ego", "ego", planned_trajectory=[[5, 0], [10, 0]]),
            agent("cav1", x=-30.0, y=0.0, planned_trajectory=[[-25, 0], [-20, 0], [-15, 0],
                  [-10, 0], [-5, 0], [0, 0]], observations=[obs("c1", 1.5, 0.0)]),
        ],
        scene_id="at",
    )
    _sg, store = stored(raw)
    corrected = answer_from_store(store, "at", "q4", "cav1")
    assert [(o.x_m, o.y_m, o.located_at_agent) for o in corrected.objects] == [(0.0, 0.0, "ego")]
    official = answer_from_store(store, "at", "q4", "cav1", RetrievalConfig(semantics="official"))
    assert [(o.x_m, o.y_m, o.located_at_agent) for o in official.objects] == [(0.0, 0.0, "ego")]


def test_partner_asker(road):
    sg, store = stored(road)
    q4 = answer_from_store(store, "road", "q4", "cav1")
    assert [round(o.x_m) for o in q4.objects] == [45]
    assert answer_from_kg(sg.kg, "q4", "cav1") == q4


def test_empty_answers_use_the_empty_templates():
    sg, store = stored(scene([agent("ego", "ego", planned_trajectory=[[10, 0]])], scene_id="e"))
    assert (
        answer_from_store(store, "e", "q1", "ego").sentence
        == "There is no notable object visible to you."
    )
    assert (
        answer_from_store(store, "e", "q2", "ego").sentence
        == "There is no object obstructing your view."
    )
    assert answer_from_kg(sg.kg, "q3").sentence == "There is no notable object invisible to you."
    assert answer_from_kg(sg.kg, "q4").sentence == "There is no notable object."


@pytest.mark.parametrize("seed", range(12))
def test_sparql_heads_equal_the_in_memory_heads(seed):
    raw = random_scene(seed, n_agents=2 + seed % 3, n_objects=10 + seed)
    sg, store = stored(raw)
    for asker in [a["agent_id"] for a in raw["agents"]]:
        for task in TASKS:
            assert answer_from_store(store, raw["scene_id"], task, asker) == answer_from_kg(
                sg.kg, task, asker
            ), (task, asker)


def test_bad_asker_task_and_scene(road):
    sg, store = stored(road)
    with pytest.raises(InputError, match="no agent"):
        answer_from_store(store, "road", "q1", "nobody")
    with pytest.raises(InputError, match="no agent"):
        answer_from_kg(sg.kg, "q1", "nobody")
    with pytest.raises(InputError, match="unknown retrieval task"):
        answer_from_kg(sg.kg, "q9")
    with pytest.raises(NotFoundError):
        answer_from_store(store, "missing", "q1", "ego")


@pytest.mark.parametrize("seed", range(6))
def test_answering_all_tasks_at_once_equals_one_by_one(seed):
    raw = random_scene(100 + seed, n_agents=3, n_objects=25)
    sg, store = stored(raw)
    for asker in [a["agent_id"] for a in raw["agents"]]:
        singles = [answer_from_store(store, raw["scene_id"], t, asker) for t in TASKS]
        assert answer_all_from_store(store, raw["scene_id"], asker) == singles
        assert answer_all_from_kg(sg.kg, asker) == singles


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("semantics", ["official", "corrected"])
def test_both_semantics_are_the_same_in_both_engines(semantics, seed):
    raw = random_scene(200 + seed, n_agents=2 + seed % 2, n_objects=20)
    sg, store = stored(raw)
    cfg = RetrievalConfig(semantics=semantics)
    for asker in [a["agent_id"] for a in raw["agents"]]:
        assert answer_all_from_store(store, raw["scene_id"], asker, cfg=cfg) == answer_all_from_kg(
            sg.kg, asker, cfg=cfg
        )
    with pytest.raises(ValueError, match="semantics"):
        RetrievalConfig(semantics="psychic")


def test_another_cavs_body_is_an_object_even_if_no_detector_reported_it():
    """CAV_1 drives toward the ego, which nobody detected: the ego's body (its shared pose) is on
    CAV_1's path — an agent object, not a hypothesis — in both engines."""
    raw = scene(
        [
            agent("ego", "ego", planned_trajectory=[[5, 0], [10, 0]]),
            agent("cav1", x=-30.0, y=0.0, planned_trajectory=[[-25, 0], [-20, 0], [-15, 0],
                  [-10, 0], [-5, 0], [0, 0]], observations=[obs("c1", -12.0, 3.0)]),
        ],
        scene_id="bodies",
    )
    sg, store = stored(raw)
    # c1, a car only CAV_1 reports 12 m from the ego in its clear view, conflicts with the ego's
    # free space: without trust it is kept (with trust: the next test)
    for cfg in (RetrievalConfig(), RetrievalConfig(semantics="official")):
        q4 = answer_from_store(store, "bodies", "q4", "cav1", cfg, trust=False)
        assert [(o.kind, o.x_m, o.y_m) for o in q4.objects] == [
            ("agent", 0.0, 0.0), ("hypothesis", -12.0, 3.0)]
        body = q4.objects[0]
        assert body.iri.endswith("/bodies/agent/ego") and body.supporting_observations == ()
        assert answer_from_kg(sg.kg, "q4", "cav1", cfg, trust=False) == q4
        # a body is an object of the labels because the asker annotated it: visible to CAV_1
        # although no detector reported it, so never one of its invisible objects (Q3)
        q3 = answer_from_store(store, "bodies", "q3", "cav1", cfg, trust=False)
        assert [o.kind for o in q3.objects] == ["hypothesis"] * len(q3.objects)
        assert answer_from_kg(sg.kg, "q3", "cav1", cfg, trust=False) == q3


def _nearest_cav_one_at_a_time(table, xy, radius_m):
    """The other-CAV match as a loop over the CAVs, one 2-vector at a time (the reference)."""
    best, best_d = None, radius_m
    for cav in table.others:
        d = float(np.hypot(*(cav.xy - xy)))
        if d < best_d:
            best, best_d = cav, d
    return ((float(xy[0]), float(xy[1])), None) if best is None else (
        (float(best.xy[0]), float(best.xy[1])), best.agent_id)


@pytest.mark.parametrize("semantics", ["official", "corrected"])
@pytest.mark.parametrize("seed", range(6))
def test_answer_points_match_the_nearest_other_cav_as_one_at_a_time(semantics, seed):
    """Rows scattered around the other CAVs (some within reach of two, one equidistant from
    two: the first CAV wins) get the location and CAV the per-CAV rule gives."""
    kg = build_kg(parse_scene(random_scene(seed, 4, 12, p_detect=0.8, span_m=(-30, 60))))
    table = table_from_kg(kg, kg.scene.ego.agent_id)
    cavs = np.array([c.xy for c in table.others])
    rng = np.random.default_rng(seed)
    near = cavs[rng.integers(0, len(cavs), 40)] + rng.normal(scale=0.8, size=(40, 2))
    tie = (cavs[0] + cavs[1]) / 2.0 + (cavs[1] - cavs[0])[::-1] * np.array([1.0, -1.0]) * 1e-3
    rows = np.vstack([near, tie, cavs[2]])
    n = len(rows)
    table = replace(
        table, xy=rows, velocity_mps=np.zeros((n, 2)), size_m=np.ones((n, 2)),
        yaw_rad=np.zeros(n), confidence=np.ones(n), visible=np.ones(n, bool),
        history=tuple(np.empty((0, 3)) for _ in range(n)), labels=(), body_of=(),
    )
    cfg = RetrievalConfig(semantics=semantics)
    got = answer_points(table, list(range(len(rows))), cfg)
    expected = [_nearest_cav_one_at_a_time(table, xy, cfg.cav_match_m) for xy in rows]
    assert got == expected
    assert sum(at is not None for _, at in got) >= 10
    assert answer_points(replace(table, others=()), [0, 1], cfg) == [
        ((float(x), float(y)), None) for x, y in rows[:2]
    ]
