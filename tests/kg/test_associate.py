import numpy as np
import pytest

from gmark_rdf.kg import AssociationConfig, associate, build_kg, build_local_evidence
from gmark_rdf.scene import parse_scene
from tests.conftest import agent, obs, random_scene, scene


def hyps_of(raw, cfg=None):
    return associate(build_local_evidence(parse_scene(raw)), cfg)


def two_agents(ego_obs, partner_obs):
    return scene([agent("ego", "ego", observations=ego_obs), agent("p", observations=partner_obs)])


def test_gate_is_strict_at_epsilon():
    # car gate is 2.0 m: exactly 2.0 apart stays two candidates, 1.999 merges
    at = hyps_of(two_agents([obs("e", 10.0, 0.0)], [obs("p", 12.0, 0.0)]))
    assert len(at) == 2 and at.is_candidate.all()
    inside = hyps_of(two_agents([obs("e", 10.0, 0.0)], [obs("p", 11.999, 0.0)]))
    assert len(inside) == 1 and not inside.is_candidate[0]


def test_class_must_match_exactly():
    h = hyps_of(two_agents([obs("e", 10, 0, cls="car")], [obs("p", 10.2, 0, cls="truck")]))
    assert len(h) == 2


def test_class_gate_table_is_configurable():
    gates = dict(AssociationConfig().gate_m)
    gates["car"] = 0.5
    h = hyps_of(two_agents([obs("e", 10, 0)], [obs("p", 10.8, 0)]), AssociationConfig(gate_m=gates))
    assert len(h) == 2
    with pytest.raises(ValueError, match="gate"):
        AssociationConfig(gate_m={"car": 1.0})


def test_noisy_or_and_confidence_weighted_mean():
    h = hyps_of(two_agents([obs("e", 10.0, 0.0, 0.9)], [obs("p", 11.0, 1.0, 0.6)]))
    assert h.confidence[0] == pytest.approx(1 - 0.1 * 0.4)
    assert h.xy[0] == pytest.approx([(0.9 * 10 + 0.6 * 11) / 1.5, 0.6 / 1.5])
    three = scene(
        [
            agent("ego", "ego", observations=[obs("e", 0, 0, 0.5)]),
            agent("p", observations=[obs("p", 0.5, 0, 0.5)]),
            agent("q", observations=[obs("q", 0.2, 0.3, 0.5)]),
        ]
    )
    h3 = hyps_of(three)
    assert len(h3) == 1
    assert h3.confidence[0] == pytest.approx(1 - 0.5**3)
    assert h3.support[0] == (0, 1, 2)


def test_unmatched_observations_stay_candidates():
    h = hyps_of(two_agents([obs("e1", 10, 0), obs("e2", 30, 0, 0.2)], [obs("p", 50, 0)]))
    assert len(h) == 3
    assert h.is_candidate.tolist() == [True, True, True]
    assert h.confidence.tolist() == [0.9, 0.2, 0.9]


def test_one_to_one_between_agents():
    # two ego detections near one partner detection: the closer pair wins, the other is a candidate
    h = hyps_of(two_agents([obs("e1", 10.0, 0.0), obs("e2", 11.2, 0.0)], [obs("p", 10.9, 0.0)]))
    assert len(h) == 2
    assert sorted(h.support, key=len) == [(0,), (1, 2)]
    # the same agent's detections are never merged, even at one point
    same = hyps_of(scene([agent("ego", "ego", observations=[obs("a", 5, 0), obs("b", 5, 0)])]))
    assert len(same) == 2


def test_candidate_merging_uses_the_same_rule():
    # two partner-only candidates that agree merge; the ego saw neither
    raw = scene(
        [
            agent("ego", "ego"),
            agent("p", observations=[obs("p", 40, 0)]),
            agent("q", observations=[obs("q", 41.5, 0)]),
        ]
    )
    h = hyps_of(raw)
    assert len(h) == 1 and h.support[0] == (0, 1)


def test_association_is_independent_of_agent_order():
    raw = random_scene(3, n_agents=3, n_objects=25)
    a = build_kg(parse_scene(raw))
    raw["agents"] = [raw["agents"][0], raw["agents"][2], raw["agents"][1]]
    b = build_kg(parse_scene(raw))
    key = lambda kg: sorted(  # noqa: E731
        tuple(sorted(kg.evidence.observations[m].obs_id for m in s)) for s in kg.hypotheses.support
    )
    assert key(a) == key(b)


def test_every_observation_supports_exactly_one_hypothesis():
    for seed in range(10):
        h = hyps_of(random_scene(seed, n_agents=4, n_objects=30))
        flat = sorted(m for s in h.support for m in s)
        assert flat == list(range(len(flat)))
        assert np.all((h.confidence >= 0) & (h.confidence <= 1))
