import pytest

from gmark_rdf.errors import InputError, NotFoundError
from gmark_rdf.heads.retrieval import (
    TASKS,
    RetrievalConfig,
    answer_all_from_kg,
    answer_all_from_store,
    answer_from_kg,
    answer_from_store,
)
from gmark_rdf.pipeline import build_scene_graph
from gmark_rdf.rdf.store import OxigraphStore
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
    assert (
        ans["q4"].sentence == "There is a car at (15.1,0.2). There is a car at (30.0,-0.4). "
        "There is a car at (45.0,3.0). "
    )
    assert ans["q1"].sentence == "There is a car at (15.1,0.2) visible to you. "
    assert ans["q3"].sentence == (
        "There is a car at (30.0,-0.4) invisible to you. "
        "There is a car at (45.0,3.0) invisible to you. "
    )
    assert ans["q2"].sentence == "There is a car at (15.1,0.2) obstructing your view. "
    first = ans["q1"].objects[0]
    assert first.supporting_agents == ("cav1", "ego")
    assert first.supporting_observations == ("c1", "e1")
    assert first.iri.endswith("/road/hyp/h0")
    assert ans["q3"].objects[0].visibility == "occluded"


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
@pytest.mark.parametrize(("first_seed", "cfg"), [
    (200, RetrievalConfig(visibility="line-of-sight")),
    (300, RetrievalConfig(occluders="nearest-unobstructed")),
], ids=["line-of-sight", "nearest-unobstructed"])
def test_the_alternative_rules_are_the_same_in_both_engines(first_seed, cfg, seed):
    raw = random_scene(first_seed + seed, n_agents=2 + seed % 2, n_objects=20)
    sg, store = stored(raw)
    for asker in [a["agent_id"] for a in raw["agents"]]:
        assert answer_all_from_store(store, raw["scene_id"], asker, cfg=cfg) == answer_all_from_kg(
            sg.kg, asker, cfg=cfg
        )


def test_line_of_sight_counts_an_undetected_object_in_clear_view_as_visible():
    # only the partner reports the car at 20 m; the ego has a clear line of sight to it
    raw = scene(
        [
            agent("ego", "ego", planned_trajectory=[[10, 0], [20, 0], [30, 0]]),
            agent("cav1", x=50.0, y=3.5, observations=[obs("c1", 20.0, 0.5)]),
        ],
        scene_id="los",
    )
    _sg, store = stored(raw)
    observed = {a.task: a.sentence for a in answer_all_from_store(store, "los", "ego")}
    assert observed["q3"] == "There is a car at (20.0,0.5) invisible to you. "
    los = RetrievalConfig(visibility="line-of-sight")
    by_los = {a.task: a.sentence for a in answer_all_from_store(store, "los", "ego", cfg=los)}
    assert by_los["q1"] == "There is a car at (20.0,0.5) visible to you. "
    assert by_los["q3"] == "There is no notable object invisible to you."
    with pytest.raises(ValueError, match="visibility"):
        RetrievalConfig(visibility="psychic")


def test_nearest_unobstructed_picks_the_nearest_boxes_in_clear_view(road):
    _sg, store = stored(road)
    cfg = RetrievalConfig(occluders="nearest-unobstructed")
    q2 = answer_from_store(store, "road", "q2", "ego", cfg)
    # the car behind the ego (8 m), the car ahead (15 m), the one off the path (32 m); the car
    # at 30 m straight ahead is shadowed by the one at 15 m
    assert [round(o.x_m) for o in q2.objects] == [-8, 15, 20]
    with pytest.raises(ValueError, match="occluders"):
        RetrievalConfig(occluders="all")
