"""Scene-level parameters of a whole split, planned together (stratified, seeded).

A kit's statistics are averages over its scenes, and a few scene-level draws dominate them:
the layout, the traffic density factor and whether the partner crosses instead of driving in
convoy. Drawn one scene at a time, a 20-scene kit could hold 13 intersections or two crossing
partners; planned together, every split holds the configured mix and only which scene gets
what is left to the seed.
"""

from __future__ import annotations

from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

from gmark_rdf.sim.geometry import FloatArray
from gmark_rdf.sim.spawn import WorldConfig


@dataclass(frozen=True, slots=True, kw_only=True)
class ScenePlan:
    """Scene-level draws made for a whole kit at once: the layout, the traffic density factor
    (the scene's log-normal draw) and whether the first partner approaches an intersection on
    a crossing arm instead of driving in convoy."""

    layout: str
    density_scale: float
    crossing_partner: bool = False


def _systematic(rng: np.random.Generator, count: int, weights: FloatArray) -> np.ndarray:
    """Category of each of ``count`` items by systematic sampling of ``weights`` (each gets its
    share to within one), shuffled."""
    cum = np.cumsum(weights, dtype=np.float64)
    points = (np.arange(count) + rng.random()) / count * cum[-1]
    out: np.ndarray = np.searchsorted(cum, points, side="right")[rng.permutation(count)]
    return out


def _lognormal_stratum_mean(sigma: float, k: int, n: int) -> float:
    """Mean of exp(sigma Z), Z standard normal, over the k-th of n equal-probability strata of
    Z: exp(sigma^2 / 2) (Phi(b - sigma) - Phi(a - sigma)) / (1 / n). The n strata together keep
    the log-normal's mean exp(sigma^2 / 2), its dense tail included."""
    nd = NormalDist()
    lo = nd.cdf(nd.inv_cdf(k / n) - sigma) if k > 0 else 0.0
    hi = nd.cdf(nd.inv_cdf((k + 1) / n) - sigma) if k + 1 < n else 1.0
    return float(np.exp(sigma * sigma / 2.0) * (hi - lo) * n)


def plan_scenes(cfg: WorldConfig, rng: np.random.Generator, count: int) -> tuple[ScenePlan, ...]:
    """Layouts, density factors and partner kinds of ``count`` scenes, stratified rather than
    drawn one scene at a time.

    Layouts: systematic sampling of ``cfg.layout_weights``. Densities: the ``count`` scenes take
    the means of the log-normal's ``count`` equal-probability strata, in a random order (so a
    kit holds one scene from its densest 1/count, one from the next, ...). Crossing partners:
    ``partner_crossing_prob`` of the intersection scenes, systematically. The scene-to-scene
    spread is the configured one; what no longer varies from kit to kit is the mix of layouts,
    of dense and sparse scenes and of crossing partners, whose luck of the draw moved a 20-scene
    kit's objects per frame by up to 27 % and its visibility shares by up to 29 % between seeds.
    """
    names = [n for n, _ in cfg.layout_weights]
    weights = np.array([w for _, w in cfg.layout_weights])
    layouts = [names[i] for i in _systematic(rng, count, weights)]
    scale = [
        _lognormal_stratum_mean(cfg.density_log_sigma, int(k), count)
        for k in rng.permutation(count)
    ]
    crossing = [False] * count
    idx = [i for i, lay in enumerate(layouts) if lay == "intersection"]
    if idx:
        p = cfg.partner_crossing_prob
        for i, c in zip(idx, _systematic(rng, len(idx), np.array([1.0 - p, p])), strict=True):
            crossing[i] = bool(c)
    return tuple(
        ScenePlan(layout=lay, density_scale=d, crossing_partner=c)
        for lay, d, c in zip(layouts, scale, crossing, strict=True)
    )
