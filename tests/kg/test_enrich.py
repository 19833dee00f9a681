import math

import numpy as np
import pytest

from gmark_rdf.kg import EnrichmentConfig, KGConfig, Status, Visibility, build_kg
from gmark_rdf.kg.features import COLUMNS, compute_features, compute_scene_action_features
from gmark_rdf.kg.geometry import compute_polyline_distance
from gmark_rdf.scene import parse_scene
from tests.conftest import agent, obs, random_scene, scene


def kg_of(raw, cfg=None):
    return build_kg(parse_scene(raw), cfg)


def test_box_behind_a_box_is_occluded_and_beside_it_is_not():
    raw = scene(
        [
            agent("ego", "ego", observations=[obs("e1", 10.0, 0.0)]),
            agent("p", x=30.0, y=20.0, observations=[obs("p1", 25.0, 0.0), obs("p2", 25.0, 6.0)]),
        ]
    )
    kg = kg_of(raw)
    # h0 = ego's car at 10 m, h1 = partner's car straight behind it, h2 = beside the line of sight
    assert kg.visibility[0, 0] == Visibility.VISIBLE
    assert kg.visibility[1, 0] == Visibility.OCCLUDED
    assert kg.occluder[1, 0] == 0
    assert kg.visibility[2, 0] == Visibility.UNCERTAIN
    assert kg.occluder[2, 0] == -1
    assert kg.visibility[1, 1] == Visibility.VISIBLE


def test_out_of_range_is_uncertain_not_occluded():
    raw = scene(
        [
            agent("ego", "ego", observations=[obs("e1", 10.0, 0.0)], sensor_range_m=20.0),
            agent("p", x=60.0, observations=[obs("p1", 25.0, 0.0)]),
        ]
    )
    kg = kg_of(raw)
    assert kg.visibility[1, 0] == Visibility.UNCERTAIN
    raw["agents"][0]["sensor_range_m"] = 30.0
    assert kg_of(raw).visibility[1, 0] == Visibility.OCCLUDED


def test_another_cav_body_occludes():
    raw = scene(
        [agent("ego", "ego"), agent("p", x=10.0, y=0.0, observations=[obs("p1", 30.0, 0.0)])]
    )
    kg = kg_of(raw)
    assert kg.visibility[0, 0] == Visibility.OCCLUDED
    assert kg.occluder[0, 0] == -2 - 1  # agent 1's body


def test_box_containing_the_viewpoint_is_no_occluder():
    # the partner's detection of the ego itself must not hide everything from the ego
    raw = scene(
        [
            agent("ego", "ego"),
            agent("p", x=-20.0, observations=[obs("p-ego", 0.3, 0.0), obs("p2", 30.0, 0.0)]),
        ]
    )
    kg = kg_of(raw)
    assert kg.coincides[0, 0]
    assert kg.visibility[1, 0] == Visibility.UNCERTAIN


def test_status_and_free_space_conflict():
    raw = scene(
        [
            agent("ego", "ego", observations=[obs("e1", 10.0, 0.0), obs("e2", 20.0, 5.0)]),
            agent("p", x=40.0, observations=[obs("p1", 10.3, 0.0), obs("p2", 20.0, -8.0)]),
        ]
    )
    kg = kg_of(raw)
    assert kg.status.tolist() == [Status.COOPERATIVE, Status.EGO_ONLY, Status.PARTNER_ONLY]
    assert kg.cooperative.tolist() == [True, False, False]
    # p2 is in the ego's range with a clear line of sight, yet the ego did not see it
    assert kg.free_space_conflict.tolist() == [False, False, True]
    assert kg.disagreement[2] == pytest.approx(0.5)


def test_class_conflict_raises_disagreement():
    raw = scene(
        [
            agent("ego", "ego", observations=[obs("e1", 10.0, 0.0, cls="car")]),
            agent("p", x=40.0, observations=[obs("p1", 10.5, 0.0, cls="truck")]),
        ]
    )
    kg = kg_of(raw)
    assert kg.class_conflict.tolist() == [0.5, 0.5]
    assert kg.disagreement[0] == pytest.approx(0.5)
    assert not kg.low_conflict[0]


def test_uncertainty_is_higher_for_candidates():
    raw = scene(
        [
            agent("ego", "ego", observations=[obs("e1", 10, 0, 0.8), obs("e2", 30, 0, 0.8)]),
            agent("p", x=40.0, observations=[obs("p1", 10, 0, 0.8)]),
        ]
    )
    kg = kg_of(raw)
    assert kg.hypotheses.is_candidate.tolist() == [False, True]
    assert kg.uncertainty[1] == pytest.approx(1 - 0.8 * 0.75)
    assert kg.uncertainty[0] == pytest.approx(1 - 0.96)


def test_polyline_distance_uses_segments():
    poly = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    d, along = compute_polyline_distance(np.array([[5.0, 3.0], [12.0, 5.0], [-3.0, -4.0]]), poly)
    assert d.tolist() == pytest.approx([3.0, 2.0, 5.0])
    assert along.tolist() == pytest.approx([0.5, 1.5, 0.0])


def test_relation_thresholds():
    cfg = KGConfig(
        enrichment=EnrichmentConfig(near_m=15.0, near_trajectory_m=10.0, path_relevant_m=2.5)
    )
    raw = scene(
        [
            agent(
                "ego",
                "ego",
                planned_trajectory=[[10.0, 0.0], [20.0, 0.0]],
                observations=[
                    obs("front", 14.9, 0.0),
                    obs("right", 2.0, 9.99),
                    obs("left", 2.0, -12.0),
                    obs("behind", -15.0, 1.0),
                    obs("diag", 10.0, 10.0),
                ],
            )
        ]
    )
    kg = kg_of(raw, cfg)
    assert kg.sector[:, 0].tolist() == [0, 3, 2, 1, 0]  # front, right, left, behind, front (45°)
    assert kg.near[:, 0].tolist() == [True, True, True, False, True]
    assert kg.near_trajectory[:, 0].tolist() == [True, True, False, False, False]
    assert kg.path_relevant[:, 0].tolist() == [True, False, False, False, False]
    assert kg.relevance[1] == pytest.approx(1 - 9.99 / 10.0)


def test_relations_are_in_each_agents_own_frame():
    raw = scene(
        [agent("ego", "ego"), agent("p", x=50.0, yaw=math.pi, observations=[obs("p1", 40.0, 0.0)])]
    )
    kg = kg_of(raw)
    assert kg.sector[0].tolist() == [0, 0]  # in front of both: the partner faces the ego
    assert kg.longitudinal_m[0, 1] == pytest.approx(10.0)


def test_motion_cues_from_history_tracks():
    past = [
        scene(
            [agent("ego", "ego", observations=[obs("e", 10.0 + t, 0.0, track_id="t1")])],
            timestamp_s=10.0 + t * 0.1,
        )
        for t in range(3)
    ]
    for frame in past:
        del frame["version"], frame["scene_id"], frame["coordinates"]
    now = scene(
        [agent("ego", "ego", observations=[obs("e", 13.0, 0.0, track_id="t1")])],
        timestamp_s=10.3,
        history=past,
    )
    kg = kg_of(now)
    assert kg.velocity_mps[0] == pytest.approx([10.0, 0.0])
    assert kg.history_xy[0].shape == (3, 3)


def test_feature_bank_has_named_columns_and_views():
    kg = kg_of(random_scene(1))
    f = compute_features(kg, "ego")
    assert f.values.shape == (len(kg), len(COLUMNS))
    assert np.isfinite(f.values).all()
    assert f.column("confidence").tolist() == pytest.approx(kg.hypotheses.confidence.tolist())
    assert f.view("motion").values.shape[1] < f.values.shape[1]
    row = compute_scene_action_features(kg, "cav1")
    assert np.isfinite(row).all()


@pytest.mark.parametrize("radius", [10.0, 25.0])
def test_feature_relevance_uses_the_configured_radius(radius):
    cfg = EnrichmentConfig(relevance_radius_m=radius)
    kg = kg_of(random_scene(3), KGConfig(enrichment=cfg))
    relevance = compute_features(kg, "ego", cfg).column("relevance")
    assert np.isfinite(kg.path_distance_m[:, 0]).all()
    np.testing.assert_array_equal(relevance, kg.relevance)
    assert (relevance > 0).any() and (relevance < 1).any()
