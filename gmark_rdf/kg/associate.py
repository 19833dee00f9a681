"""Stage 2, conservative class-gated association across agents.

Gate: two observations may describe one object only if their classes are equal and their
centres are closer than ε(class) (strictly). Affinity α = 1 − d/ε.

Assignment is greedy by affinity over the gated pairs, merging clusters with union-find:
a merge is taken only if the two clusters come from disjoint sets of agents (so each
hypothesis holds at most one observation per agent: one-to-one between agents) and their
fused positions still pass the gate. Single-observation clusters are *candidates*, and the
candidate–candidate merge is that same rule. Why greedy and not Hungarian: it treats N agents
symmetrically and order-independently in one pass, it is O(P log P) in the gated pairs P
found by a k-d tree (so the whole stage is ~ n log n), and with conservative gates competing
matches are rare, so it equals the Hungarian optimum on almost every real scene (ties are
broken by observation order, so the result is deterministic).

Fused position: confidence-weighted mean; confidence: noisy-or c_h = 1 − Π(1 − c_o).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from gmark_rdf.kg.config import AssociationConfig
from gmark_rdf.kg.model import Hypotheses, LocalEvidence
from gmark_rdf.scene.model import CLASSES

_WEIGHT_FLOOR = 1e-6


def gate_array(cfg: AssociationConfig) -> np.ndarray:
    """ε per class index, metres."""
    return np.array([cfg.gate_m[c] for c in CLASSES], dtype=np.float64)


def compute_gated_pairs(ev: LocalEvidence, cfg: AssociationConfig) -> tuple[np.ndarray, np.ndarray]:
    """Observation pairs (P, 2) that pass the gate (same class, other agent, d < ε), and α (P,)."""
    n = len(ev.observations)
    if n < 2:
        return np.empty((0, 2), dtype=np.int64), np.empty(0)
    gates = gate_array(cfg)
    pairs = cKDTree(ev.xy).query_pairs(r=float(gates.max()), output_type="ndarray")
    if len(pairs) == 0:
        return np.empty((0, 2), dtype=np.int64), np.empty(0)
    i, j = pairs[:, 0], pairs[:, 1]
    same = (ev.class_index[i] == ev.class_index[j]) & (ev.agent_index[i] != ev.agent_index[j])
    pairs = pairs[same]
    i, j = pairs[:, 0], pairs[:, 1]
    diff = ev.xy[i] - ev.xy[j]
    d = np.hypot(diff[:, 0], diff[:, 1])
    eps = gates[ev.class_index[i]]
    keep = d < eps
    pairs, d, eps = pairs[keep], d[keep], eps[keep]
    return pairs.astype(np.int64), 1.0 - d / eps


def associate(ev: LocalEvidence, cfg: AssociationConfig | None = None) -> Hypotheses:
    """Group observations into object hypotheses (see the module docstring for the rule)."""
    cfg = cfg or AssociationConfig()
    n = len(ev.observations)
    pairs, alpha = compute_gated_pairs(ev, cfg)
    gates = gate_array(cfg)
    w = np.maximum(ev.confidence, _WEIGHT_FLOOR)
    parent = list(range(n))
    agents = [1 << int(a) for a in ev.agent_index]
    sw = w.tolist()
    sx = (w * ev.xy[:, 0]).tolist()
    sy = (w * ev.xy[:, 1]).tolist()

    def find(k: int) -> int:
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    # Highest affinity first; stable sort keeps observation order on ties.
    for p in np.argsort(-alpha, kind="stable").tolist():
        a, b = find(int(pairs[p, 0])), find(int(pairs[p, 1]))
        if a == b or agents[a] & agents[b]:
            continue
        dx = sx[a] / sw[a] - sx[b] / sw[b]
        dy = sy[a] / sw[a] - sy[b] / sw[b]
        if dx * dx + dy * dy >= gates[ev.class_index[pairs[p, 0]]] ** 2:
            continue
        keep, gone = (a, b) if a < b else (b, a)
        parent[gone] = keep
        agents[keep] |= agents[gone]
        sw[keep] += sw[gone]
        sx[keep] += sx[gone]
        sy[keep] += sy[gone]

    clusters: dict[int, list[int]] = {}
    for k in range(n):
        clusters.setdefault(find(k), []).append(k)
    support = tuple(tuple(m) for m in clusters.values())  # ordered by first observation
    return _fuse(ev, support)


def _fuse(ev: LocalEvidence, support: tuple[tuple[int, ...], ...]) -> Hypotheses:
    """Fused state of each cluster, vectorized over clusters (segment sums in member order)."""
    h = len(support)
    if h == 0:
        return Hypotheses(
            support=(),
            class_index=np.empty(0, np.int64),
            xy=np.empty((0, 2)),
            confidence=np.empty(0),
            size_m=np.empty((0, 2)),
            yaw_rad=np.empty(0),
            spread_m=np.empty(0),
            is_candidate=np.empty(0, bool),
            cluster_of=np.empty(0, np.int64),
        )
    members = np.fromiter((m for s in support for m in s), np.int64, len(ev.observations))
    sizes = np.fromiter((len(s) for s in support), np.int64, h)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    cluster = np.repeat(np.arange(h), sizes)  # cluster of each member, member order
    c = ev.confidence[members]
    w = np.maximum(c, _WEIGHT_FLOOR)
    wsum = np.add.reduceat(w, starts)
    xy = np.add.reduceat(w[:, None] * ev.xy[members], starts, axis=0) / wsum[:, None]
    size = np.add.reduceat(w[:, None] * ev.size_m[members], starts, axis=0) / wsum[:, None]
    conf = 1.0 - np.multiply.reduceat(1.0 - c, starts)  # noisy-or
    conf[sizes == 1] = c[starts[sizes == 1]]  # exactly the detection's own confidence
    sq = np.sum((ev.xy[members] - xy[cluster]) ** 2, axis=1)
    spread = np.sqrt(np.add.reduceat(w * sq, starts) / wsum)
    # yaw of the most confident member (the first in member order on ties)
    best = members[np.lexsort((-c, cluster))[starts]]
    return Hypotheses(
        support=support,
        class_index=ev.class_index[members[starts]],
        xy=xy,
        confidence=conf,
        size_m=size,
        yaw_rad=ev.yaw_rad[best],
        spread_m=spread,
        is_candidate=sizes == 1,
        cluster_of=_cluster_of(members, sizes),
    )


def _cluster_of(members: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    out = np.empty(len(members), dtype=np.int64)
    out[members] = np.repeat(np.arange(len(sizes)), sizes)
    return out
