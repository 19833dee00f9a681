"""Kit-level stratification of scene parameters and the convoy of the two CAVs."""

from collections import Counter

import numpy as np
import pytest

from gmark_rdf.sim import spawn
from gmark_rdf.sim.config import SimConfig
from gmark_rdf.sim.kit import plan_split
from gmark_rdf.sim.plan import _lognormal_stratum_mean, plan_scenes
from gmark_rdf.sim.roads import build_road
from gmark_rdf.sim.world import CONVOY_SLACK_M, WorldConfig, _keep_convoy_gaps, simulate_scene


def test_stratum_means_keep_the_log_normal_mean():
    for sigma in (0.5, 1.0):
        for n in (1, 4, 20):
            means = [_lognormal_stratum_mean(sigma, k, n) for k in range(n)]
            assert np.mean(means) == pytest.approx(np.exp(sigma**2 / 2))
            assert means == sorted(means)
    # the top 5 % of exp(Z): e^(1/2) (1 - Phi(1 - 1.645)) / 0.05
    assert _lognormal_stratum_mean(1.0, 19, 20) == pytest.approx(8.6, abs=0.05)


def test_every_kit_gets_the_same_mix_of_layouts_densities_and_partners():
    cfg = WorldConfig()
    mixes = []
    for seed in range(5):
        plans = plan_scenes(cfg, np.random.default_rng(seed), 20)
        layouts = Counter(p.layout for p in plans)
        # weights 0.35 / 0.4 / 0.25 of 20 scenes: exactly 7 / 8 / 5, whatever the seed
        assert layouts == {"highway": 7, "intersection": 8, "curved": 5}
        expected = sorted(_lognormal_stratum_mean(cfg.density_log_sigma, k, 20) for k in range(20))
        assert sorted(p.density_scale for p in plans) == pytest.approx(expected)
        crossing = [p for p in plans if p.crossing_partner]
        assert all(p.layout == "intersection" for p in crossing) and len(crossing) in (1, 2)
        mixes.append([p.layout for p in plans])
    assert len({tuple(m) for m in mixes}) > 1  # which scene gets what still varies


def test_a_split_plan_depends_on_the_seed_only():
    a = plan_split(SimConfig(), 3, "train", 16)
    assert a == plan_split(SimConfig(), 3, "train", 16)
    assert a != plan_split(SimConfig(), 4, "train", 16)
    assert a != plan_split(SimConfig(), 3, "val", 16)


def test_density_scale_sets_the_traffic():
    kw = dict(cfg=WorldConfig(), seed=5, n_frames=1, layout="highway")
    sparse = simulate_scene(density_scale=0.3, **kw).frames[0]
    dense = simulate_scene(density_scale=3.0, **kw).frames[0]
    assert len(dense.ids) > 3 * len(sparse.ids)


def test_convoy_starts_together_with_a_clear_lane_between():
    cfg = WorldConfig()
    for seed in range(6):
        rng = np.random.default_rng(seed)
        road = build_road("highway", rng)
        a = spawn.initial_state(road, 2, cfg, rng, density_scale=6.0, crossing=False).arrays()
        assert a["v"][1] == a["v"][0] and a["v0"][1] == a["v0"][0] and a["keep_gap"][1] != 0
        lo, hi = sorted((a["s"][0], a["s"][1]))
        lane = (a["path"] == a["path"][0]) & (np.abs(a["off"] - a["off"][0]) < 1.0)
        between = lane & (a["s"] > lo) & (a["s"] < hi)
        assert not between[2:].any()


def _convoy(ego_s, partner_s, keep_gap, partner_v=5.0):
    road = build_road("highway", np.random.default_rng(0))
    paths = list(road.paths)
    a = {
        "path": np.zeros(2),
        "s": np.array([ego_s, partner_s]),
        "off": np.zeros(2),
        "v": np.array([20.0, partner_v]),
        "v0": np.array([25.0, 25.0]),
        "cruise": np.array([25.0, 25.0]),
        "keep_gap": np.array([0.0, keep_gap]),
    }
    xy, _ = paths[0].sample(a["s"], a["off"])
    _keep_convoy_gaps(paths, a, xy)
    return a


def test_the_ego_waits_for_a_partner_left_behind():
    held = _convoy(1000.0, 1000.0 - 20.0 - CONVOY_SLACK_M - 30.0, keep_gap=-20.0)
    assert held["v0"][0] == pytest.approx(5.0 + 0.5 - 0.15 * 30.0)  # toward the partner's speed
    assert held["v0"][1] > held["v"][0]  # the partner hurries to close up
    on_time = _convoy(1000.0, 1000.0 - 20.0 - CONVOY_SLACK_M + 1.0, keep_gap=-20.0)
    assert on_time["v0"][0] == 25.0  # within the slack the ego cruises
    ahead = _convoy(1000.0, 1000.0 + 60.0, keep_gap=20.0)
    assert ahead["v0"][1] < ahead["v"][0] and ahead["v0"][0] == 25.0  # the partner waits
