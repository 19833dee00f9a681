"""kg.trust: a partner's claim in the ego's free space is flagged, an occluded one is not."""

import dataclasses

import numpy as np
import pytest

from gmark_rdf.kg.config import TrustConfig
from gmark_rdf.kg.features import COLUMNS, compute_features
from gmark_rdf.kg.model import Status, Visibility
from gmark_rdf.kg.pipeline import build_kg
from gmark_rdf.perception.detection import REALISTIC
from gmark_rdf.scene.parse import parse_scene
from tests.conftest import agent, obs, scene


def _kg(history=()):
    """Ego at the origin sees a car at (10, 0); the partner at (40, 4) claims a car hidden
    behind it (20, 0.3) and a ghost in open space (12, -10)."""
    raw = scene(
        [
            agent("ego", "ego", sensor_range_m=60.0, observations=[obs("e1", 10.0, 0.0)]),
            agent(
                "p",
                x=40.0,
                y=4.0,
                sensor_range_m=60.0,
                observations=[obs("p1", 10.3, 0.0), obs("hidden", 20.0, 0.3),
                              obs("ghost", 12.0, -10.0)],
            ),
        ],
        history=list(history),
    )
    return build_kg(parse_scene(raw))


def _row(kg, obs_id):
    ids = [o.obs_id for o in kg.evidence.observations]
    return next(k for k, s in enumerate(kg.hypotheses.support) if ids[s[0]] == obs_id)


def test_ghost_in_free_space_is_flagged_and_hidden_object_is_not():
    kg = _kg()
    ghost, hidden, seen = _row(kg, "ghost"), _row(kg, "hidden"), _row(kg, "e1")
    assert kg.status[ghost] == kg.status[hidden] == Status.PARTNER_ONLY
    assert kg.visibility[hidden, 0] == Visibility.OCCLUDED
    assert kg.conflicts_ego_free_space.tolist() == [k == ghost for k in range(len(kg))]
    # p_d = 0.85 * falloff(15.6 m) (clear box): trust = 0.85 (1 - p_d) / (0.85 (1 - p_d) + 0.15)
    p_d = 0.85 / (1 + np.exp((np.hypot(12, 10) - 55) / 8))
    expected = 0.85 * (1 - p_d) / (0.85 * (1 - p_d) + 0.15)
    assert kg.trust[ghost] == pytest.approx(expected, abs=1e-9)
    assert kg.trust[hidden] == kg.trust[seen] == 1.0


def test_an_ego_detection_there_in_the_history_restores_trust():
    past = {
        "timestamp_s": 9.9,
        "coordinates": "ego",
        "agents": [agent("ego", "ego", observations=[obs("e9", 12.0, -10.0)])],
    }
    kg = _kg([past])
    ghost = _row(kg, "ghost")
    assert kg.trust[ghost] == 1.0 and not kg.conflicts_ego_free_space[ghost]


def test_far_claims_are_not_flagged():
    """At 60 m the ego detects a car with p ≈ 0.3: its silence says little."""
    raw = scene(
        [
            agent("ego", "ego", sensor_range_m=80.0),
            agent("p", x=50.0, observations=[obs("far", 60.0, -5.0)]),
        ]
    )
    kg = build_kg(parse_scene(raw))
    assert kg.free_space_conflict.tolist() == [True]
    assert 0.5 < kg.trust[0] < 1.0 and not kg.conflicts_ego_free_space[0]


def test_psi_has_the_trust_columns():
    kg = _kg()
    psi = compute_features(kg, "ego")
    assert psi.column("trust").tolist() == kg.trust.tolist()
    assert psi.column("conflicts_ego_free_space").tolist() == [
        float(v) for v in kg.conflicts_ego_free_space
    ]
    assert {"trust", "conflicts_ego_free_space"} <= set(COLUMNS)


def test_the_detector_model_is_the_realistic_profile():
    cfg = TrustConfig()
    for cls, p in REALISTIC.p_max:
        assert cfg.p_max[cls] == p
    for cls, r in REALISTIC.range50_m:
        assert cfg.range50_m[cls] == r
    assert cfg.falloff_width_m == REALISTIC.falloff_width_m
    assert cfg.occluded_floor == REALISTIC.occluded_floor


@pytest.mark.parametrize(
    "change", [{"prior_honest": 1.0}, {"flag_below": -0.1}, {"history_frames": -1},
               {"p_max": {"car": 0.8}}]
)
def test_bad_trust_config_is_refused(change):
    with pytest.raises(ValueError):
        dataclasses.replace(TrustConfig(), **change)
