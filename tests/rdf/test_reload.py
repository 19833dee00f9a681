"""A stored scene graph reloads into the KG it was written from: every field, arrays exactly."""

from __future__ import annotations

import copy
import itertools
from pathlib import Path
from typing import Any

import pytest

from gmark_rdf.errors import NotFoundError, StoredGraphError
from gmark_rdf.heads.retrieval import (
    SEMANTICS,
    RetrievalConfig,
    answer_all_from_kg,
    answer_all_from_store,
)
from gmark_rdf.kg import build_kg
from gmark_rdf.kg.config import AssociationConfig, KGConfig
from gmark_rdf.rdf import iri
from gmark_rdf.rdf.journal import JournaledStore
from gmark_rdf.rdf.materialize import to_text
from gmark_rdf.rdf.reload import load_kg, stored_form
from gmark_rdf.rdf.store import OxigraphStore
from gmark_rdf.scene import parse_scene
from gmark_rdf.sim.synth import synth_scene
from tests.conftest import agent, moving_scene, obs, random_scene, scene
from tests.rdf.kg_compare import differences

NS = "https://w3id.org/gmark/ns#"


def stored(store: Any, raw: dict[str, Any]) -> Any:
    """Build ``raw``'s KG, put its graph into ``store``; the KG."""
    kg = build_kg(parse_scene(raw))
    store.put_scene(kg.scene.scene_id, to_text(kg))
    return kg


def assert_reloads(store: Any, kg: Any) -> Any:
    back = load_kg(store, kg.scene.scene_id)
    assert differences(back, stored_form(kg)) == []
    assert to_text(back).body == to_text(stored_form(kg)).body  # it writes the stored graph
    return back


@pytest.mark.parametrize("seed", range(12))
def test_random_scenes_reload_equal_to_their_kg(seed: int) -> None:
    raw = random_scene(seed, 2 + seed % 3, 10 + 2 * seed)
    store = OxigraphStore()
    kg = stored(store, raw)
    assert len(kg) > 0
    assert differences(stored_form(kg), kg) == []  # nothing of these scenes is left out
    assert differences(load_kg(store, kg.scene.scene_id), kg) == []


@pytest.mark.parametrize(("seed", "agents"), [(0, 2), (1, 2), (2, 3), (3, 4)])
def test_simulated_scenes_with_history_reload_their_chains(seed: int, agents: int) -> None:
    raw = synth_scene(agents=agents, seed=seed, history=5)
    store = OxigraphStore()
    kg = stored(store, raw)
    back = assert_reloads(store, kg)
    assert len(kg.scene.history) == 5 and back.scene.history == ()
    chained = int((kg.temporal.predecessor >= 0).sum())
    assert chained > 0 and int((back.temporal.predecessor >= 0).sum()) == chained
    # what the motion heads and features read is the original's, not only the stored form's
    for field in ("age_s", "track_velocity_mps", "heading_rad", "turn_rate_rad_s"):
        assert differences(getattr(back.temporal, field), getattr(kg.temporal, field)) == []
    assert differences(back.history_xy, kg.history_xy) == []
    assert differences(back.velocity_mps, kg.velocity_mps) == []
    # the history frames keep only chain members: those of the original on some chain
    on_chain = {fj for k in range(len(kg)) for fj in kg.temporal.chain(k)}
    assert sum(len(f.xy) for f in back.temporal.frames) == len(on_chain)


@pytest.mark.parametrize("seed", [1, 2, 3, 4, 7])
def test_chains_that_skip_frames_reload_their_gaps(seed: int) -> None:
    # the moving scenes drop detections now and then: chains bridge those frames (kg.temporal)
    raw = moving_scene(seed)
    store = OxigraphStore()
    kg = stored(store, raw)
    times = [[kg.temporal.frames[f].t_s for f, _ in kg.temporal.chain(k)] for k in range(len(kg))]
    gapped = [t for t in times if any(a - b > 0.15 for a, b in itertools.pairwise(t))
              or (t and kg.scene.timestamp_s - t[0] > 0.15)]
    assert gapped, "the scene should have a chain that skips a frame"
    back = assert_reloads(store, kg)
    assert [[back.temporal.frames[f].t_s for f, _ in back.temporal.chain(k)]
            for k in range(len(back))] == times
    assert differences(back.temporal.track_velocity_mps, kg.temporal.track_velocity_mps) == []


def test_a_partner_message_older_than_its_frame_reloads_its_compensation() -> None:
    raw = random_scene(5, 3, 20)
    raw["agents"][1]["timestamp_s"] = raw["timestamp_s"] - 0.3
    raw["agents"][2]["timestamp_s"] = raw["timestamp_s"] - 0.1
    for o in raw["agents"][1]["observations"]:
        o["velocity_mps"] = [4.0, -0.5]
    store = OxigraphStore()
    kg = stored(store, raw)
    back = assert_reloads(store, kg)
    assert [a.latency_s for a in back.agents] == pytest.approx([0.0, 0.3, 0.1])
    assert differences(back, kg) == []


def test_flags_reload_as_a_set_and_a_plan_free_agent_with_the_default_step() -> None:
    raw = scene([
        agent("ego", "ego", planned_trajectory=[[5, 0], [10, 0]], trajectory_dt_s=0.25,
              observations=[obs("e1", 10.0, 0.0, flags=["b", "a", "b"]), obs("e2", 30.0, 2.0)]),
        agent("p", x=40.0, y=4.0, trajectory_dt_s=0.1,
              observations=[obs("p1", 10.4, 0.0, track_id="t9")]),
    ])
    store = OxigraphStore()
    kg = stored(store, raw)
    back = assert_reloads(store, kg)
    assert back.scene.observations[0].flags == ("a", "b")
    assert [a.trajectory_dt_s for a in back.agents] == [0.25, 0.5]
    # only what the graph does not record changes: the flags' order, the empty plan's step
    changed = {d.split(":")[0].rsplit(".", 1)[-1] for d in differences(stored_form(kg), kg)}
    assert changed == {"flags", "trajectory_dt_s"}


def test_the_journal_store_reloads_after_a_restart_and_a_compaction(tmp_path: Path) -> None:
    raws = [synth_scene(agents=3, seed=7, history=4), random_scene(8, 3, 25)]
    store = JournaledStore(tmp_path)
    kgs = [stored(store, r) for r in raws]
    store.close()
    again = JournaledStore(tmp_path)
    for kg in kgs:
        assert_reloads(again, kg)
    again.compact()
    again.close()
    third = JournaledStore(tmp_path)
    for kg in kgs:
        assert_reloads(third, kg)
    third.close()


@pytest.mark.parametrize("seed", range(6))
def test_q1_q4_from_the_reloaded_kg_equal_the_sparql_answers(seed: int) -> None:
    raw = synth_scene(agents=2 + seed % 2, seed=seed, history=2) if seed % 3 == 0 \
        else random_scene(seed, 3, 25)
    store = OxigraphStore()
    kg = stored(store, raw)
    back = load_kg(store, kg.scene.scene_id)
    for semantics in SEMANTICS:
        cfg = RetrievalConfig(semantics=semantics)
        for a in back.agents:
            mem = [x.to_dict() for x in answer_all_from_kg(back, a.agent_id, cfg=cfg)]
            sparql = answer_all_from_store(store, kg.scene.scene_id, a.agent_id, cfg=cfg)
            assert mem == [x.to_dict() for x in sparql]


def test_a_missing_scene_is_not_found() -> None:
    with pytest.raises(NotFoundError, match="no scene 'nope'"):
        load_kg(OxigraphStore(), "nope")


def _set_x(subject: str) -> Any:
    def update(g: str, sid: str) -> str:
        return (f"DELETE {{ GRAPH <{g}> {{ <{subject}> <{NS}x> ?x }} }} "
                f"INSERT {{ GRAPH <{g}> {{ <{subject}> <{NS}x> 55.5e0 }} }} "
                f"WHERE {{ GRAPH <{g}> {{ <{subject}> <{NS}x> ?x }} }}")
    return update


#: an edit of a stored graph -> what load_kg says of it
EDITS = {
    # what association finds changes
    "a detection moved": (lambda g, sid: _set_x(iri.observation_iri(sid, "a0/1"))(g, sid),
                          "the graph was changed after it was written"),
    # a derived value no longer matches what association finds
    "a fused position moved": (lambda g, sid: _set_x(iri.hypothesis_iri(sid, "h0"))(g, sid),
                               "the graph was changed after it was written"),
    "no order of the detections": (
        lambda g, sid: f"DELETE {{ GRAPH <{g}> {{ ?d <{NS}index> ?i }} }} WHERE {{ GRAPH <{g}> "
                       f"{{ ?d a <{NS}Detection> ; <{NS}index> ?i }} }}",
        "POST the scene again"),
    "a malformed value": (
        lambda g, sid: f'INSERT DATA {{ GRAPH <{g}> {{ <{iri.agent_iri(sid, "ego")}> <{NS}x> '
                       f'"far"^^<{NS}x> }} }}',
        "cannot be read back"),
}


@pytest.mark.parametrize("edit", sorted(EDITS))
def test_a_graph_edited_after_it_was_written_is_a_stored_graph_error(edit: str) -> None:
    raw = random_scene(3, 2, 15)
    assert raw["agents"][0]["observations"][0]["obs_id"] == "a0/1"
    update, says = EDITS[edit]
    store = OxigraphStore()
    stored(store, raw)
    store.update_raw(update(iri.scene_graph_iri(raw["scene_id"]), raw["scene_id"]))
    with pytest.raises(StoredGraphError, match=says):
        load_kg(store, raw["scene_id"])


#: a chain member's edited timestamp -> what load_kg says (track/2 made newer than track/1;
#: non-finite; track/1 newer than the scene at 10.0 — each was a 409 by accident of the old depth
#: grouping, or a NaN frame / a 500 from the motion fit)
TIMESTAMP_EDITS = {
    "newer than its successor": (2, None, "do not go strictly back in time"),
    "NaN": (2, "NaN", "not all at finite times"),
    "-INF": (2, "-INF", "not all at finite times"),
    "newer than the scene": (1, "10.5", "before the scene's"),
}


@pytest.mark.parametrize("edit", sorted(TIMESTAMP_EDITS))
def test_chain_timestamps_that_cannot_be_a_history_are_a_stored_graph_error(edit: str) -> None:
    raw = synth_scene(agents=2, seed=0, history=5)
    store = OxigraphStore()
    kg = stored(store, raw)
    k = next(k for k in range(len(kg)) if len(kg.temporal.chain(k)) >= 2)
    back, value, says = TIMESTAMP_EDITS[edit]
    if value is None:
        value = repr(kg.scene.timestamp_s - 0.01)
    sid, g = raw["scene_id"], iri.scene_graph_iri(raw["scene_id"])
    node = iri.track_state_iri(sid, iri.hyp_id(k), back)
    store.update_raw(
        f"DELETE {{ GRAPH <{g}> {{ <{node}> <{NS}timestamp> ?t }} }} "
        f'INSERT {{ GRAPH <{g}> {{ <{node}> <{NS}timestamp> "{value}"'
        f"^^<http://www.w3.org/2001/XMLSchema#double> }} }} "
        f"WHERE {{ GRAPH <{g}> {{ <{node}> <{NS}timestamp> ?t }} }}")
    with pytest.raises(StoredGraphError, match=says):
        load_kg(store, sid)


def test_reload_reads_the_graph_not_a_cache() -> None:
    raw = random_scene(9, 2, 15)
    store = OxigraphStore()
    stored(store, raw)
    moved = copy.deepcopy(raw)
    moved["agents"][0]["pose"]["y_m"] = 1.5
    kg = stored(store, moved)  # replaces the scene
    assert load_kg(store, raw["scene_id"]).agents[0].pose.y_m == 1.5
    assert differences(load_kg(store, raw["scene_id"]), kg) == []


CONFIDENCE_WEIGHTS = AssociationConfig(position_weights="confidence")


def _merged_scene() -> dict[str, Any]:
    raw = random_scene(3, 2, 15)
    precision = build_kg(parse_scene(raw)).hypotheses.xy
    confidence = build_kg(parse_scene(raw), KGConfig(association=CONFIDENCE_WEIGHTS)).hypotheses.xy
    assert precision.shape == confidence.shape and not (precision == confidence).all()
    return raw


def test_the_position_weighting_reloads_from_the_association_plan() -> None:
    raw = _merged_scene()
    kg = build_kg(parse_scene(raw), KGConfig(association=CONFIDENCE_WEIGHTS))
    store = OxigraphStore()
    store.put_scene(kg.scene.scene_id, to_text(kg))
    assert differences(load_kg(store, kg.scene.scene_id), stored_form(kg)) == []
    # the plan says what was used: claiming precision weights for these positions is an edit
    store.update_raw(
        f'DELETE {{ GRAPH ?g {{ ?p <{NS}positionWeighting> ?w }} }} '
        f'INSERT {{ GRAPH ?g {{ ?p <{NS}positionWeighting> "precision" }} }} '
        f'WHERE {{ GRAPH ?g {{ ?p <{NS}positionWeighting> ?w }} }}')
    with pytest.raises(StoredGraphError, match="changed after it was written"):
        load_kg(store, kg.scene.scene_id)


def test_a_plan_without_a_position_weighting_is_read_as_confidence_weights() -> None:
    # graphs stored before the plan named its weighting were fused by confidence
    raw = _merged_scene()
    kg = build_kg(parse_scene(raw), KGConfig(association=CONFIDENCE_WEIGHTS))
    store = OxigraphStore()
    store.put_scene(kg.scene.scene_id, to_text(kg))
    terms = ("positionWeighting", "detectorSigma", "detectorSigmaPerMetre", "partnerPoseSigma",
             "partnerYawSigma")
    for term in terms:
        store.update_raw(f"DELETE WHERE {{ GRAPH ?g {{ ?p <{NS}{term}> ?v }} }}")
    assert differences(load_kg(store, kg.scene.scene_id), stored_form(kg)) == []


def _set_plan(store: Any, term: str, value: str) -> None:
    store.update_raw(
        f"DELETE {{ GRAPH ?g {{ ?p <{NS}{term}> ?w }} }} "
        f"INSERT {{ GRAPH ?g {{ ?p <{NS}{term}> {value} }} }} "
        f"WHERE {{ GRAPH ?g {{ ?p <{NS}{term}> ?w }} }}")


@pytest.mark.parametrize(("term", "value", "says"), [
    ("positionWeighting", '"loudest"', "position_weights"),
    ("positionWeighting", '""', "position_weights"),  # not read as "none given"
    ("detectorSigma", '"INF"^^<http://www.w3.org/2001/XMLSchema#double>', "detector_sigma_m"),
    ("detectorSigma", '"1e-300"^^<http://www.w3.org/2001/XMLSchema#double>', "detector_sigma_m"),
    ("partnerYawSigma", '"-0.1"^^<http://www.w3.org/2001/XMLSchema#double>', "partner_yaw"),
])
def test_a_bad_plan_value_is_a_stored_graph_error(term: str, value: str, says: str) -> None:
    """Not a ZeroDivisionError (an infinite sigma made every weight 0) nor NaN positions (one
    that underflows): the service's 409, not a 500."""
    raw = _merged_scene()
    store = OxigraphStore()
    stored(store, raw)
    _set_plan(store, term, value)
    with pytest.raises(StoredGraphError, match=says):
        load_kg(store, raw["scene_id"])


def test_a_second_association_plan_is_a_stored_graph_error() -> None:
    raw = random_scene(3, 2, 15)
    store = OxigraphStore()
    stored(store, raw)
    g = iri.scene_graph_iri(raw["scene_id"])
    store.update_raw(f'INSERT DATA {{ GRAPH <{g}> {{ <urn:plan> a <{NS}AssociationPlan> ; '
                     f'<{NS}positionWeighting> "confidence" }} }}')
    with pytest.raises(StoredGraphError, match="2 association plans"):
        load_kg(store, raw["scene_id"])


def test_non_default_noise_terms_reload_from_the_plan() -> None:
    """The sigmas are read back, not assumed to be the defaults: a KG built with others (which
    move the fused boxes) reloads equal, and reloading it as if with the defaults would not."""
    raw = _merged_scene()
    cfg = AssociationConfig(detector_sigma_m=0.4, detector_sigma_per_m=0.02,
                            partner_pose_sigma_m=0.5, partner_yaw_sigma_rad=0.05)
    kg = build_kg(parse_scene(raw), KGConfig(association=cfg))
    assert not (kg.hypotheses.xy == build_kg(parse_scene(raw)).hypotheses.xy).all()
    store = OxigraphStore()
    store.put_scene(kg.scene.scene_id, to_text(kg))
    back = load_kg(store, kg.scene.scene_id)
    assert back.association == cfg
    assert differences(back, stored_form(kg)) == []


@pytest.mark.parametrize("moved", [("ego", (3.0, 0.0)), ("cav1", (10.0, 0.0))])
def test_a_kg_of_an_edited_scene_reloads(moved: tuple[str, tuple[float, float]]) -> None:
    """An edit moves an agent but not what it measured (``Observation.range_m``): the graph
    records each detection's range, so the stored pose is not what reload derives it from."""
    from gmark_rdf.scene.edit import with_agent_state

    raw = _merged_scene()
    parsed = parse_scene(raw)
    agent_id = moved[0] if moved[0] == "ego" else parsed.agents[1].agent_id
    edited = with_agent_state(parsed, agent_id, xy=moved[1])
    kg = build_kg(edited)
    store = OxigraphStore()
    store.put_scene(kg.scene.scene_id, to_text(kg))
    assert differences(load_kg(store, kg.scene.scene_id), stored_form(kg)) == []
