"""Stage 2, conservative class-gated association across agents.

Gate: two observations may describe one object only if their classes are equal and their
centres are closer than ε(class) (strictly). Affinity α = 1 − d/ε.

Assignment is greedy by affinity over the gated pairs, merging clusters with union-find:
a merge is taken only if the two clusters come from disjoint sets of agents (so each
hypothesis holds at most one observation per agent: one-to-one between agents) and their
fused positions still pass the gate. Single-observation clusters are *candidates*, and the
candidate–candidate merge is that same rule. Why greedy and not Hungarian: it treats N agents
symmetrically and order-independently in one pass, it is O(P log P) in the gated pairs P
found by a k-d tree (so the whole stage is ~ n log n; scenes of at most
``BRUTE_FORCE_OBSERVATIONS`` compare all pairs instead, which is cheaper there and gives the
same pairs), and with conservative gates competing matches are rare, so it equals the
Hungarian optimum on almost every real scene (ties in affinity are broken by observation
order, pair (i, j) before (i, j') before (i', ·) for i < i', j < j', so the result is
deterministic).

Fused position: the mean of the members weighted by precision, w_o = c_o / σ_o², where σ_o²
is what the provenance says of the observation's position error (``AssociationConfig``): the
detector's (σ₀ + σ₁ r_o)² at the range r_o from the CAV that made it, plus, for a partner's
box, the partner pose's σ_p² + (σ_θ r_o)². A box the ego saw near itself thus outweighs the same
car seen by a partner 40 m away (measured on the real dev sample, learned heads: NQ1/NQ4 F1
+0.02, NQ2 +0.003, NQ5 L2 −0.23 m against confidence weights). The merge test uses these fused
positions too. Size: confidence-weighted mean; spread: the confidence-weighted RMS distance of
the members to the fused position; confidence: noisy-or c_h = 1 − Π(1 − c_o).
"""

from __future__ import annotations

import math
from functools import lru_cache
from itertools import accumulate, chain

import numpy as np

from gmark_rdf.kg.config import DEFAULT_GATE_M, AssociationConfig
from gmark_rdf.kg.model import Hypotheses, LocalEvidence
from gmark_rdf.scene.model import CLASSES

_WEIGHT_FLOOR = 1e-6


# Below this many observations, gating compares all pairs directly; above it a k-d tree finds
# the candidate pairs (the same pairs, in the same order; ~ n log n).
BRUTE_FORCE_OBSERVATIONS = 64


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


_DEFAULT_GATES = _frozen(np.array([DEFAULT_GATE_M[c] for c in CLASSES], dtype=np.float64))


def gate_array(cfg: AssociationConfig) -> np.ndarray:
    """ε per class index, metres (read-only)."""
    if cfg.gate_m is DEFAULT_GATE_M:
        return _DEFAULT_GATES
    return _frozen(np.array([cfg.gate_m[c] for c in CLASSES], dtype=np.float64))


def compute_gated_pairs(ev: LocalEvidence, cfg: AssociationConfig) -> tuple[np.ndarray, np.ndarray]:
    """Observation pairs (P, 2) that pass the gate (same class, other agent, d < ε), and α (P,).

    Pairs are (i, j) with i < j, in lexicographic order."""
    n = len(ev.observations)
    if n < 2:
        return np.empty((0, 2), dtype=np.int64), np.empty(0)
    gates = gate_array(cfg)
    if n <= BRUTE_FORCE_OBSERVATIONS:
        return _gated_pairs_brute(ev, gates)
    return _gated_pairs_tree(ev, gates)


@lru_cache(maxsize=BRUTE_FORCE_OBSERVATIONS + 1)
def _upper_pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """All (i, j), i < j < n, in lexicographic order, as two read-only index arrays."""
    i, j = np.triu_indices(n, 1)
    return _frozen(i), _frozen(j)


def _gated_pairs_brute(ev: LocalEvidence, gates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every pair's distance at once: for small n, cheaper than building a tree."""
    i, j = _upper_pairs(len(ev.observations))
    x, y = ev.xy[:, 0], ev.xy[:, 1]
    d = np.hypot(x[i] - x[j], y[i] - y[j])
    cls, agent = ev.class_index, ev.agent_index
    eps = gates[cls[i]]
    ok = (d < eps) & (cls[i] == cls[j]) & (agent[i] != agent[j])
    keep = ok.nonzero()[0]
    pairs = np.empty((len(keep), 2), dtype=np.int64)
    pairs[:, 0] = i[keep]
    pairs[:, 1] = j[keep]
    return pairs, 1.0 - d[keep] / eps[keep]


def _gated_pairs_tree(ev: LocalEvidence, gates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Candidate pairs within the largest gate from a k-d tree, then the exact gate."""
    from scipy.spatial import cKDTree  # ~0.5 s to import: only for scenes that need the tree

    pairs = cKDTree(ev.xy).query_pairs(r=float(gates.max()), output_type="ndarray")
    if len(pairs) == 0:
        return np.empty((0, 2), dtype=np.int64), np.empty(0)
    i, j = pairs[:, 0], pairs[:, 1]
    same = (ev.class_index[i] == ev.class_index[j]) & (ev.agent_index[i] != ev.agent_index[j])
    pairs = pairs[same]
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]  # the tree's order is its own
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
    if len(pairs) == 0:  # nothing to merge: every observation is a candidate
        return _fuse(ev, tuple((k,) for k in range(n)), list(range(n)), None)
    gate2 = [g**2 for g in gate_array(cfg)[ev.class_index[pairs[:, 0]]].tolist()]
    first, second = pairs[:, 0].tolist(), pairs[:, 1].tolist()
    w = compute_position_weights(ev, cfg)
    parent = list(range(n))
    agents = [1 << a for a in ev.agent_index.tolist()]
    sw = w.tolist()
    sx = (w * ev.xy[:, 0]).tolist()
    sy = (w * ev.xy[:, 1]).tolist()

    def find(k: int) -> int:
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    # Highest affinity first; pairs come in (i, j) order and the stable sort keeps it on ties.
    for p in (-alpha).argsort(kind="stable").tolist():
        a, b = find(first[p]), find(second[p])
        if a == b or agents[a] & agents[b]:
            continue
        dx = sx[a] / sw[a] - sx[b] / sw[b]
        dy = sy[a] / sw[a] - sy[b] / sw[b]
        if dx * dx + dy * dy >= gate2[p]:
            continue
        keep, gone = (a, b) if a < b else (b, a)
        parent[gone] = keep
        agents[keep] |= agents[gone]
        sw[keep] += sw[gone]
        sx[keep] += sx[gone]
        sy[keep] += sy[gone]

    # clusters numbered by first observation, members in observation order
    number: dict[int, int] = {}
    cluster_of = [number.setdefault(find(k), len(number)) for k in range(n)]
    members: list[list[int]] = [[] for _ in number]
    for k, c in enumerate(cluster_of):
        members[c].append(k)
    return _fuse(ev, tuple(tuple(m) for m in members), cluster_of, w)


def compute_position_weights(ev: LocalEvidence, cfg: AssociationConfig) -> np.ndarray:
    """(N,) weight of each observation in its hypothesis' position (module docstring)."""
    c = np.maximum(ev.confidence, _WEIGHT_FLOOR)
    if cfg.position_weights == "confidence" or len(c) == 0:
        return c
    # the range each detection was measured at (fixed when parsed: a question that moves its
    # asker does not move what the asker saw, so association stays independent of the poses)
    r = ev.range_m
    var = (cfg.detector_sigma_m + cfg.detector_sigma_per_m * r) ** 2
    partner = np.array([a.role != "ego" for a in ev.agents]).take(ev.agent_index)
    var += partner * (cfg.partner_pose_sigma_m**2 + (cfg.partner_yaw_sigma_rad * r) ** 2)
    out: np.ndarray = c / var
    return out


def _fuse(
    ev: LocalEvidence,
    support: tuple[tuple[int, ...], ...],
    cluster_of: list[int],
    position_weight: np.ndarray | None,
) -> Hypotheses:
    """Fused state of each cluster (segment sums in member order): on Python floats when no
    cluster has more than two members, else on arrays."""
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
    if max(map(len, support)) <= 2:
        return _fuse_pairs(ev, support, cluster_of, position_weight)
    return _fuse_arrays(ev, support, cluster_of, position_weight)


def _fuse_arrays(
    ev: LocalEvidence,
    support: tuple[tuple[int, ...], ...],
    cluster_of: list[int],
    position_weight: np.ndarray | None,
) -> Hypotheses:
    """:func:`_fuse` of a non-empty ``support`` on arrays, vectorized over clusters."""
    h = len(support)
    size_list = list(map(len, support))
    n = len(cluster_of)
    members = np.fromiter(chain.from_iterable(support), np.int64, n)
    sizes = np.fromiter(size_list, np.int64, h)
    starts = np.fromiter(accumulate(size_list[:-1], initial=0), np.int64, h)
    cluster = np.arange(h).repeat(sizes)  # cluster of each member, member order
    single = sizes == 1
    c = ev.confidence[members]
    w = np.maximum(c, _WEIGHT_FLOOR)
    wsum = np.add.reduceat(w, starts)
    # x, y, length, width of the members; their confidence-weighted means per cluster
    state = np.concatenate((ev.xy, ev.size_m), axis=1).take(members, axis=0)
    mean = np.add.reduceat(w[:, None] * state, starts, axis=0) / wsum[:, None]
    if position_weight is None:  # no merges: every position is its one observation's
        xy = mean[:, 0:2]
    else:
        pw = position_weight[members]
        xy = np.add.reduceat(pw[:, None] * state[:, 0:2], starts, axis=0)
        xy /= np.add.reduceat(pw, starts)[:, None]
    # noisy-or; a candidate's is exactly its detection's own confidence
    conf = np.where(single, c[starts], 1.0 - np.multiply.reduceat(1.0 - c, starts))
    sq = np.add.reduce((state[:, 0:2] - xy.take(cluster, axis=0)) ** 2, axis=1)
    spread = np.sqrt(np.add.reduceat(w * sq, starts) / wsum)
    # yaw of the most confident member (the first in member order on ties)
    best = members[np.lexsort((-c, cluster))[starts]]
    return Hypotheses(
        support=support,
        class_index=ev.class_index[members[starts]],
        xy=xy,
        confidence=conf,
        size_m=mean[:, 2:4],
        yaw_rad=ev.yaw_rad[best],
        spread_m=spread,
        is_candidate=single,
        cluster_of=np.fromiter(cluster_of, np.int64, n),
    )


def _fuse_pairs(
    ev: LocalEvidence,
    support: tuple[tuple[int, ...], ...],
    cluster_of: list[int],
    position_weight: np.ndarray | None,
) -> Hypotheses:
    """:func:`_fuse` on Python floats when no cluster has more than two members (every 2-CAV
    scene): each segment sum is then one addition (or none), which numpy's ``reduceat`` and
    this loop compute alike, and every other expression is the array path's, in its order."""
    conf = ev.confidence.tolist()
    x, y = ev.xy.T.tolist()
    length, width = ev.size_m.T.tolist()
    pw = None if position_weight is None else position_weight.tolist()
    cls = ev.class_index.tolist()
    yaw = ev.yaw_rad.tolist()
    out_xy, out_size, out_conf, out_yaw, out_spread, out_cls = [], [], [], [], [], []
    for m in support:
        i = m[0]
        ci = conf[i]
        wi = max(ci, _WEIGHT_FLOOR)
        if len(m) == 1:
            mx, my = wi * x[i] / wi, wi * y[i] / wi
            mean_l, mean_w = wi * length[i] / wi, wi * width[i] / wi
            if pw is None:
                fx, fy = mx, my
            else:
                fx, fy = pw[i] * x[i] / pw[i], pw[i] * y[i] / pw[i]
            dx, dy = x[i] - fx, y[i] - fy
            spread = math.sqrt(wi * (dx * dx + dy * dy) / wi)
            c_h, best = ci, i
        else:
            j = m[1]
            cj = conf[j]
            wj = max(cj, _WEIGHT_FLOOR)
            wsum = wi + wj
            mx = (wi * x[i] + wj * x[j]) / wsum
            my = (wi * y[i] + wj * y[j]) / wsum
            mean_l = (wi * length[i] + wj * length[j]) / wsum
            mean_w = (wi * width[i] + wj * width[j]) / wsum
            if pw is None:
                fx, fy = mx, my
            else:
                pwi, pwj = pw[i], pw[j]
                psum = pwi + pwj
                fx, fy = (pwi * x[i] + pwj * x[j]) / psum, (pwi * y[i] + pwj * y[j]) / psum
            dxi, dyi, dxj, dyj = x[i] - fx, y[i] - fy, x[j] - fx, y[j] - fy
            spread = math.sqrt((wi * (dxi * dxi + dyi * dyi) + wj * (dxj * dxj + dyj * dyj))
                               / wsum)
            c_h = 1.0 - (1.0 - ci) * (1.0 - cj)
            best = j if cj > ci else i  # the most confident, the first on ties
        out_xy.append((fx, fy))
        out_size.append((mean_l, mean_w))
        out_conf.append(c_h)
        out_yaw.append(yaw[best])
        out_spread.append(spread)
        out_cls.append(cls[i])
    h = len(support)
    return Hypotheses(
        support=support,
        class_index=np.array(out_cls, dtype=np.int64),
        xy=np.array(out_xy, dtype=np.float64),
        confidence=np.array(out_conf, dtype=np.float64),
        size_m=np.array(out_size, dtype=np.float64),
        yaw_rad=np.array(out_yaw, dtype=np.float64),
        spread_m=np.array(out_spread, dtype=np.float64),
        is_candidate=np.array([len(m) == 1 for m in support], dtype=bool).reshape(h),
        cluster_of=np.array(cluster_of, dtype=np.int64).reshape(len(cluster_of)),
    )
