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


CONFIDENCE_ONLY = AssociationConfig(position_weights="confidence")


def test_noisy_or_and_confidence_weighted_mean():
    h = hyps_of(two_agents([obs("e", 10.0, 0.0, 0.9)], [obs("p", 11.0, 1.0, 0.6)]), CONFIDENCE_ONLY)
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


def test_precision_weights_trust_the_near_observer_and_the_ego_pose():
    # the ego 10 m from the car, the partner (at x = 60) 49 m from it: the ego's box weighs more
    raw = scene([agent("ego", "ego", observations=[obs("e", 10.0, 0.0, 0.9, length_m=4.0)]),
                 agent("p", x=60.0, observations=[obs("p", 11.0, 1.0, 0.6, length_m=5.0)])])
    h = hyps_of(raw)
    cfg = AssociationConfig()
    var_e = (cfg.detector_sigma_m + cfg.detector_sigma_per_m * 10.0) ** 2
    r_p = float(np.hypot(49.0, 1.0))
    var_p = ((cfg.detector_sigma_m + cfg.detector_sigma_per_m * r_p) ** 2
             + cfg.partner_pose_sigma_m**2 + (cfg.partner_yaw_sigma_rad * r_p) ** 2)
    w_e, w_p = 0.9 / var_e, 0.6 / var_p
    assert h.xy[0] == pytest.approx([(w_e * 10 + w_p * 11) / (w_e + w_p), w_p / (w_e + w_p)])
    assert h.xy[0][0] < 10.1  # confidence weights alone put it at 10.4
    assert h.confidence[0] == pytest.approx(1 - 0.1 * 0.4)  # confidence is not weighted
    assert h.size_m[0][0] == pytest.approx((0.9 * 4.0 + 0.6 * 5.0) / 1.5)  # size: by confidence
    # spread: the confidence-weighted RMS distance of the two boxes to the fused position
    d2 = [np.sum((np.array(p) - h.xy[0]) ** 2) for p in ((10.0, 0.0), (11.0, 1.0))]
    assert h.spread_m[0] == pytest.approx(np.sqrt((0.9 * d2[0] + 0.6 * d2[1]) / 1.5))


def test_precision_weights_between_partners_follow_the_range():
    # no ego box: of two partners the nearer one dominates, whatever the confidence order
    raw = scene([agent("ego", "ego"),
                 agent("p", x=12.0, observations=[obs("p", 10.0, 0.0, 0.5)]),
                 agent("q", x=50.0, observations=[obs("q", 11.0, 0.0, 0.9)])])
    h = hyps_of(raw)
    assert len(h) == 1 and h.xy[0][0] < 10.3
    assert hyps_of(raw, CONFIDENCE_ONLY).xy[0][0] > 10.6


def test_the_merge_test_uses_the_fused_positions_it_reports():
    # p merges with e first (closest); q is 1.9 m from the fused box under confidence weights
    # but 2.0 m or more under precision weights (the fused box stays at the ego's): q stays out
    raw = scene([agent("ego", "ego", observations=[obs("e", 10.0, 0.0, 0.9)]),
                 agent("p", x=60.0, observations=[obs("p", 10.9, 0.0, 0.9)]),
                 agent("q", x=60.0, observations=[obs("q", 12.35, 0.0, 0.9)])])
    assert sorted(map(len, hyps_of(raw, CONFIDENCE_ONLY).support)) == [3]
    assert sorted(map(len, hyps_of(raw).support)) == [1, 2]


def test_the_position_noise_model_is_the_realistic_profile():
    from gmark_rdf.perception.detection import REALISTIC

    cfg = AssociationConfig()
    assert cfg.position_weights == "precision"
    assert cfg.detector_sigma_m == REALISTIC.pos_sigma_m
    assert cfg.detector_sigma_per_m == REALISTIC.pos_sigma_per_m
    assert cfg.partner_pose_sigma_m == REALISTIC.partner_pose_sigma_m
    assert cfg.partner_yaw_sigma_rad == REALISTIC.partner_yaw_sigma_rad


@pytest.mark.parametrize(
    ("change", "says"),
    [({"position_weights": "range"}, "position_weights"),
     ({"detector_sigma_m": 0.0}, "detector_sigma_m"),
     ({"partner_yaw_sigma_rad": -0.01}, "partner_yaw_sigma_rad"),
     # an infinite sigma made every weight 0 (ZeroDivisionError), a tiny one underflowed the
     # variance to 0 (NaN positions): a variance must be finite, positive and weighable
     ({"detector_sigma_m": float("inf")}, "detector_sigma_m"),
     ({"detector_sigma_m": 1e-300}, "detector_sigma_m"),
     ({"detector_sigma_per_m": float("nan")}, "detector_sigma_per_m"),
     ({"partner_pose_sigma_m": 1e200}, "partner_pose_sigma_m"),
     ({"detector_sigma_m": "0.1"}, "detector_sigma_m"),
     ({"partner_pose_sigma_m": True}, "partner_pose_sigma_m")],
)
def test_a_bad_position_noise_setting_is_refused(change, says):
    with pytest.raises(ValueError, match=says):
        AssociationConfig(**change)


def test_the_extreme_accepted_noise_settings_give_finite_positions():
    far = scene([agent("ego", "ego", observations=[obs("e", 990.0, 0.0, 0.01)]),
                 agent("p", x=-990.0, yaw=3.0, observations=[obs("p", 990.5, 0.0, 1.0)])])
    for cfg in (AssociationConfig(detector_sigma_m=1e-3, detector_sigma_per_m=0.0,
                                  partner_pose_sigma_m=0.0, partner_yaw_sigma_rad=0.0),
                AssociationConfig(detector_sigma_m=100.0, detector_sigma_per_m=1.0,
                                  partner_pose_sigma_m=100.0, partner_yaw_sigma_rad=3.2)):
        h = hyps_of(far, cfg)
        assert len(h) == 1 and np.isfinite(h.xy).all() and 990.0 <= h.xy[0][0] <= 990.5


def test_the_range_is_the_observation_s_own_and_moving_its_agent_later_keeps_it():
    from gmark_rdf.scene.edit import with_agent_state

    raw = scene([agent("ego", "ego", observations=[obs("e", 10.0, 0.0, 0.9)]),
                 agent("p", x=60.0, observations=[obs("p", 11.0, 1.0, 0.6)])])
    parsed = parse_scene(raw)
    assert [o.range_m for o in parsed.observations] == pytest.approx([10.0, np.hypot(49.0, 1.0)])
    moved = with_agent_state(parsed, "p", xy=(12.0, 0.0))  # a question puts its asker elsewhere
    assert moved.observations == parsed.observations
    a = associate(build_local_evidence(parsed))
    b = associate(build_local_evidence(moved))
    assert np.array_equal(a.xy, b.xy)


def test_a_late_message_s_ranges_are_from_the_brought_forward_pose():
    raw = scene([agent("ego", "ego"),
                 agent("p", x=60.0, observations=[obs("p", 11.0, 1.0, velocity_mps=[2.0, 0.0]),
                                                  obs("q", 30.0, 0.0)])])
    raw["agents"][1]["velocity_mps"] = [10.0, 0.0]
    raw["agents"][1]["timestamp_s"] = raw["timestamp_s"] - 0.1
    p = parse_scene(raw).agents[1]
    assert p.latency_s == pytest.approx(0.1) and p.pose.x_m == pytest.approx(61.0)
    assert [o.range_m for o in p.observations] == pytest.approx([np.hypot(49.8, 1.0), 31.0])
