"""Q1–Q9 of one asker from a KG: questions from the scene, the chain, answers traced to rows."""

from __future__ import annotations

import numpy as np
import pytest

from gmark_rdf.errors import InputError
from gmark_rdf.heads.answers import TASKS, answer_tasks, other_cav, scene_questions
from gmark_rdf.heads.chain import HeadsConfig
from gmark_rdf.heads.motion import MotionConfig, compute_row_future
from gmark_rdf.heads.objects import table_from_kg
from gmark_rdf.heads.retrieval import SEMANTICS, RetrievalConfig, answer_all_from_kg
from gmark_rdf.kg import build_kg
from gmark_rdf.qa import text as T
from gmark_rdf.scene import parse_scene
from gmark_rdf.sim.synth import synth_scene
from tests.conftest import agent, obs, random_scene, scene


def kg_of(raw):
    return build_kg(parse_scene(raw))


def three_cavs():
    """Partners listed 'zeta' before 'alpha': the other CAV of the ego is the one that sorts
    first, not the one listed first."""
    plan = [[5.0 * k, 0.0] for k in range(1, 7)]
    return scene([
        agent("ego", "ego", planned_trajectory=plan, velocity_mps=[10.0, 0.0],
              observations=[obs("e1", 12.0, 0.3, velocity_mps=[8.0, 0.0]),
                            obs("e2", 25.0, -3.5)]),
        agent("zeta", x=-20.0, y=3.5, planned_trajectory=[[-15, 3.5], [-10, 3.5]],
              observations=[obs("z1", 12.2, 0.2)]),
        agent("alpha", x=40.0, y=-3.5, planned_trajectory=[[40.0 + 2 * k, -3.5]
                                                          for k in range(1, 31)],
              trajectory_dt_s=0.1, observations=[obs("a1", 25.1, -3.4)]),
    ])


def test_the_other_cav_is_the_first_partner_by_id_for_the_ego_and_the_ego_for_a_partner():
    kg = kg_of(three_cavs())
    assert other_cav(table_from_kg(kg, "ego")).agent_id == "alpha"
    assert other_cav(table_from_kg(kg, "zeta")).agent_id == "ego"
    qs = scene_questions(table_from_kg(kg, "ego"))
    # alpha's plan at 0.1 s steps is stated at 0.5 s steps, as every TE6
    assert qs[6].endswith("Context: CAV_1 is at (40.0,-3.5). Its planned future trajectory is "
                          "[(50.0,-3.5),(60.0,-3.5),(70.0,-3.5),(80.0,-3.5),(90.0,-3.5),"
                          "(100.0,-3.5)]. Notable object context: ")
    assert qs[1].startswith("I am CAV_EGO at (0.0,0.0). What are the notable objects visible to "
                            "me near my planned future trajectory [(5.0,0.0),(10.0,0.0),")
    zeta = scene_questions(table_from_kg(kg, "zeta"))
    assert zeta[4].startswith("I am CAV_1 at (-20.0,3.5). Is there anything I need to be aware "
                              "of if my planned future trajectory is [(-15.0,3.5),(-10.0,3.5),"
                              "(-10.0,3.5),")  # a 1 s plan: its last waypoint held
    assert "CAV_EGO is at (0.0,0.0)" in zeta[6]
    six = answer_tasks(kg, "ego", ["q6"])[0]
    assert six.extra["other_cav"] == "alpha" and six.sentence.startswith("CAV_1 is at (40.0,-3.5)")
    assert [o.kind for o in six.objects] == ["agent"] and six.objects[0].iri.endswith("/alpha")


@pytest.mark.parametrize("seed", range(4))
def test_q1_q4_of_the_chain_are_the_retrieval_heads_answers(seed):
    kg = kg_of(synth_scene(agents=2 + seed % 2, seed=seed, history=3) if seed % 2
               else random_scene(seed, 3, 25))
    for semantics in SEMANTICS:
        cfg = HeadsConfig(retrieval=RetrievalConfig(semantics=semantics))
        for a in kg.agents:
            got = [x.to_dict() for x in answer_tasks(kg, a.agent_id, ("q1", "q2", "q3", "q4"),
                                                     cfg)]
            want = [x.to_dict() for x in answer_all_from_kg(kg, a.agent_id, cfg=cfg.retrieval)]
            assert got == want


def test_q5_objects_are_the_q4_hypotheses_with_their_predicted_futures():
    for seed in range(20):
        kg = kg_of(synth_scene(seed=seed, history=5))
        q4, q5, q7 = answer_tasks(kg, "ego", ("q4", "q5", "q7"))
        if len(q4.objects) >= 2:
            break
    assert [o.iri for o in q5.objects] == [o.iri for o in q4.objects]
    assert [o.iri for o in q7.objects] == [o.iri for o in q4.objects]
    table, cfg = table_from_kg(kg, "ego"), MotionConfig()
    for o in q5.objects:
        if o.located_at_agent is not None:
            continue
        k = int(o.iri.rsplit("/h", 1)[1])
        end = compute_row_future(table, k, cfg)[-1]
        assert o.extra["future"] == [round(float(end[0]), 1), round(float(end[1]), 1)]
        assert o.extra["action"] == T.ACTION_CLASSES[o.extra["action_index"]]
        assert (o.x_m, o.y_m) == tuple(map(float, table.xy[k]))
    assert T.answer_nq5([T.MovingObject(location=(o.x_m, o.y_m), action=o.extra["action_index"],
                                        future=tuple(o.extra["future"]))
                         for o in q5.objects]) == q5.sentence


def test_q8_and_q9_structure_what_their_sentences_say():
    kg = kg_of(random_scene(2, 2, 0))  # an empty road: the plan is kept
    q8, q9 = answer_tasks(kg, "ego", ("q8", "q9"))
    plan = kg.agents[0].planned_trajectory
    assert q9.extra["waypoints"] == [[round(x, 1), round(y, 1)] for x, y in plan.tolist()]
    assert q9.sentence == T.answer_nq9(q9.extra["waypoints"])
    s, st = q8.extra["speed"], q8.extra["steering"]
    assert q8.sentence == T.answer_nq8(s["index"], st["index"])
    assert (s["name"], st["name"]) == (T.SPEED_CLASSES[s["index"]],
                                       T.STEERING_CLASSES[st["index"]])
    assert q8.objects == q9.objects == ()


def test_the_ego_alone_has_no_other_cav():
    kg = kg_of(scene([agent("ego", "ego", planned_trajectory=[[5, 0], [10, 0]],
                            observations=[obs("e1", 8.0, 0.0)])]))
    q6, q7 = answer_tasks(kg, "ego", ("q6", "q7"))
    assert q6.sentence == T.NQ6_NO_OTHER_CAV and q6.objects == ()  # was "" (a 200 with no text)
    assert q6.extra == {"other_cav": None, "notable": None, "future": None, "action": None}
    assert len(q7.objects) == 1 and q7.objects[0].iri.endswith("/hyp/h0")


def test_every_task_answers_for_every_asker_of_a_three_cav_scene():
    kg = kg_of(synth_scene(agents=3, seed=4, history=3))
    for a in kg.agents:
        answers = answer_tasks(kg, a.agent_id, TASKS)
        assert [x.task for x in answers] == list(TASKS)
        assert all(x.sentence for x in answers if x.task != "q2")
        assert np.asarray(answers[8].extra["waypoints"]).shape == (6, 2)


def test_bad_tasks_and_askers_are_input_errors():
    kg = kg_of(random_scene(1, 2, 5))
    with pytest.raises(InputError, match="unknown task 'q10'") as e:
        answer_tasks(kg, "ego", ["q10"])
    assert "q1, q2" in e.value.problems[0].expected
    with pytest.raises(InputError, match="no agent 'cav7'"):
        answer_tasks(kg, "cav7", ["q5"])
