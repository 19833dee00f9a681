"""Stage 2b, temporal links: every hypothesis of the current frame linked to its predecessor in
the scene's history, and the motion its chain of predecessors implies.

Each history frame (oldest first) is associated exactly as the current frame is
(``kg.associate``), giving that frame's hypotheses. The hypotheses of frame f are linked to those
of frame f − 1, one-to-one:

1. **by track id** where detections carry one: h and p share an (agent, track id) among their
   supporting detections (most shared ids first, then the nearer pair) — each agent's own
   tracker already decided these are one object;
2. **gated** otherwise: same class and ‖x_h − (x_p + v_p Δt)‖ < ε(class) + s_max(class) Δt,
   greedy by distance (v_p: p's own chain velocity when it has one, else zero, so the
   allowance s_max Δt covers what p may have moved; s_max = ``max_speed_mps``).

A hypothesis still unlinked then looks further back, frame f − 2, f − 3, … while that frame is
at most ``max_gap_s`` older than f − 1, by track id only, among the hypotheses there that no
newer one has taken: a chain bridges the frames in which every CAV missed its object (one missed
detection would otherwise restart the chain, and its velocity would come from 0.1 s of position
noise). Not by the gate: over a gap its allowance s_max Δt grows to metres in which clutter and
new objects would be taken for the missed one (measured with gated bridges, simulated val split
NQ3 F1 0.282 -> 0.269, NQ5 L2 3.23 -> 3.47 m).

A chain is followed back from each current hypothesis through its predecessors. Its motion, all
in the ego frame of the current frame (the history is expressed in it, SCENE_FORMAT.md):

* ``age_s`` = t_now − t of the oldest chain member (0 without a predecessor);
* ``track_velocity_mps`` = least-squares slope of the last ``fit_points`` chain positions and the
  current one (NaN without a predecessor);
* ``heading_rad`` = direction of that velocity when the speed is at least ``min_heading_speed_mps``,
  else the hypothesis' box yaw;
* ``turn_rate_rad_s`` = heading change between the displacement over the older and over the
  newer half of the chain, divided by the time between their midpoints (long baselines keep
  decimetre position noise small against the displacement); 0 with fewer than 3 positions or
  less than 1 m of displacement in either half.

Nothing here looks at future frames: a scene's history is, by the contract, strictly older.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gmark_rdf.kg.associate import associate, gate_array
from gmark_rdf.kg.config import AssociationConfig, TemporalConfig
from gmark_rdf.kg.evidence import build_local_evidence
from gmark_rdf.kg.model import (
    FrameHypotheses,
    Hypotheses,
    IntArray,
    LocalEvidence,
    TemporalLinks,
    chain_back,
)
from gmark_rdf.scene.model import CLASSES, FloatArray, Scene

_EMPTY = np.empty((0, 3))


def link_history(
    scene: Scene,
    hyps: Hypotheses,
    ev: LocalEvidence,
    cfg: TemporalConfig | None = None,
    assoc: AssociationConfig | None = None,
) -> TemporalLinks:
    """Temporal links of the current hypotheses ``hyps`` (of evidence ``ev``) into the history."""
    cfg = cfg or _DEFAULT
    assoc = assoc or AssociationConfig()
    n_h = len(hyps)
    if not scene.history:
        return TemporalLinks(
            frames=(),
            predecessor_frame=np.full(n_h, -1, dtype=np.int64),
            predecessor=np.full(n_h, -1, dtype=np.int64),
            track_xy=(_EMPTY,) * n_h,
            age_s=np.zeros(n_h),
            track_velocity_mps=np.full((n_h, 2), np.nan),
            heading_rad=hyps.yaw_rad.copy(),
            turn_rate_rad_s=np.zeros(n_h),
        )
    gates = gate_array(assoc)
    slack = np.array([cfg.max_speed_mps[c] for c in CLASSES])
    frames: list[FrameHypotheses] = []
    seen: list[_Frame] = []
    for hist in scene.history:
        past_ev = build_local_evidence(
            Scene(scene_id=scene.scene_id, coordinates=scene.coordinates, current=hist)
        )
        cur = _Frame.of(past_ev, associate(past_ev, assoc), hist.timestamp_s)
        pred_f, pred = _link_back(seen, cur, gates, slack, cfg.max_gap_s)
        frames.append(
            FrameHypotheses(
                t_s=cur.t_s,
                xy=cur.xy,
                class_index=cur.cls,
                predecessor_frame=pred_f,
                predecessor=pred,
            )
        )
        cur.velocity = _chain_velocity(seen, pred_f, pred, cur)
        seen.append(cur)
    now = _Frame.of(ev, hyps, scene.timestamp_s)
    predecessor_frame, predecessor = _link_back(seen, now, gates, slack, cfg.max_gap_s)
    tracks = []
    age, heading, turn = np.zeros(n_h), hyps.yaw_rad.copy(), np.zeros(n_h)
    velocity = np.full((n_h, 2), np.nan)
    for k in range(n_h):
        rows = [
            (frames[f].t_s, *frames[f].xy[j])
            for f, j in reversed(
                chain_back(frames, int(predecessor_frame[k]), int(predecessor[k]))
            )
        ]
        track = np.array(rows, dtype=np.float64).reshape(-1, 3)
        tracks.append(track)
        if len(track):
            m = compute_chain_motion(track, (scene.timestamp_s, *hyps.xy[k]), cfg)
            age[k], velocity[k], turn[k] = m.age_s, m.velocity_mps, m.turn_rate_rad_s
            if m.heading_rad is not None:
                heading[k] = m.heading_rad
    return TemporalLinks(
        frames=tuple(frames),
        predecessor_frame=predecessor_frame,
        predecessor=predecessor,
        track_xy=tuple(tracks),
        age_s=age,
        track_velocity_mps=velocity,
        heading_rad=heading,
        turn_rate_rad_s=turn,
    )


_DEFAULT = TemporalConfig()


@dataclass(slots=True)
class _Frame:
    """One frame's hypotheses as the linker needs them."""

    t_s: float
    xy: FloatArray
    cls: IntArray
    tracks: list[set[tuple[str, str]]]  # (agent id, track id) of each hypothesis' support
    velocity: FloatArray  # (Hf, 2) chain velocity known at this frame, zero if none
    taken: np.ndarray  # (Hf,) bool: the predecessor of a hypothesis of a newer frame

    @classmethod
    def of(cls, ev: LocalEvidence, hyps: Hypotheses, t_s: float) -> _Frame:
        obs = ev.observations
        tracks = [
            {(obs[m].agent_id, t) for m in members if (t := obs[m].track_id) is not None}
            for members in hyps.support
        ]
        return cls(
            t_s=t_s,
            xy=hyps.xy,
            cls=hyps.class_index,
            tracks=tracks,
            velocity=np.zeros((len(hyps), 2)),
            taken=np.zeros(len(hyps), dtype=bool),
        )

    def rows(self, idx: IntArray) -> _Frame:
        """The frame reduced to the hypotheses ``idx`` (in that order)."""
        return _Frame(
            t_s=self.t_s,
            xy=self.xy[idx],
            cls=self.cls[idx],
            tracks=[self.tracks[i] for i in idx.tolist()],
            velocity=self.velocity[idx],
            taken=self.taken[idx],
        )


def _link_back(
    seen: list[_Frame], cur: _Frame, gates: FloatArray, slack: FloatArray, max_gap_s: float
) -> tuple[IntArray, IntArray]:
    """(frame index into ``seen``, hypothesis index) of the predecessor of every hypothesis of
    ``cur``, -1 if none: the previous frame first, then older ones for what is still unlinked
    (see the module docstring). Marks the predecessors taken."""
    n = len(cur.xy)
    pred_f = np.full(n, -1, dtype=np.int64)
    pred = np.full(n, -1, dtype=np.int64)
    if not seen:
        return pred_f, pred
    newest = seen[-1].t_s
    for f in range(len(seen) - 1, -1, -1):
        prev = seen[f]
        if newest - prev.t_s > max_gap_s + 1e-9:
            break
        open_i = np.flatnonzero(pred < 0)
        free_j = np.flatnonzero(~prev.taken)
        if not len(open_i):
            break
        if not len(free_j):
            continue
        whole = len(open_i) == n and len(free_j) == len(prev.xy)
        gated = f == len(seen) - 1  # bridges by track id only
        link = (
            _link(prev, cur, gates, slack, gated=gated)
            if whole
            else _link(prev.rows(free_j), cur.rows(open_i), gates, slack, gated=gated)
        )
        hit = link >= 0
        i, j = open_i[hit], free_j[link[hit]]
        pred_f[i], pred[i] = f, j
        prev.taken[j] = True
    return pred_f, pred


def _link(
    prev: _Frame | None, cur: _Frame, gates: FloatArray, slack: FloatArray, *, gated: bool = True
) -> IntArray:
    """Predecessor in ``prev`` of every hypothesis of ``cur`` (-1 if none), one-to-one: by shared
    track ids, then (``gated``) by the gate."""
    out = np.full(len(cur.xy), -1, dtype=np.int64)
    if prev is None or len(prev.xy) == 0 or len(cur.xy) == 0:
        return out
    link = [-1] * len(cur.xy)
    taken: set[int] = set()
    cur_cls, prev_cls = cur.cls.tolist(), prev.cls.tolist()
    # 1. shared track ids: most shared first, then nearest (prev's hypotheses found by id)
    owners: dict[tuple[str, str], list[int]] = {}
    for j, tj in enumerate(prev.tracks):
        for t in tj:
            owners.setdefault(t, []).append(j)
    found: list[tuple[int, int, int]] = []  # (shared, i, j)
    for i, ti in enumerate(cur.tracks):
        shared: dict[int, int] = {}
        for t in ti:
            for j in owners.get(t, ()):
                shared[j] = shared.get(j, 0) + 1
        found += [(n, i, j) for j, n in shared.items() if cur_cls[i] == prev_cls[j]]
    if found:
        n_sh, ii, jj = np.array(found, dtype=np.int64).T
        gap = np.hypot(*(cur.xy[ii] - prev.xy[jj]).T).tolist()
        pairs = sorted(zip((-n_sh).tolist(), gap, ii.tolist(), jj.tolist(), strict=True))
        for _, _, i, j in pairs:
            if link[i] < 0 and j not in taken:
                link[i] = j
                taken.add(j)
    if not gated:
        out[:] = link
        return out
    # 2. gated by position, the predecessor brought forward by its chain velocity
    dt = cur.t_s - prev.t_s
    predicted = prev.xy + prev.velocity * dt
    d = np.hypot(cur.xy[:, None, 0] - predicted[:, 0], cur.xy[:, None, 1] - predicted[:, 1])
    limit = gates[cur.cls] + slack[cur.cls] * dt
    ok = (cur.cls[:, None] == prev.cls) & (d < limit[:, None])
    gi, gj = ok.nonzero()
    order = np.lexsort((gj, gi, d[gi, gj]))  # by distance, then (i, j)
    for i, j in zip(gi[order].tolist(), gj[order].tolist(), strict=True):
        if link[i] < 0 and j not in taken:
            link[i] = j
            taken.add(j)
    out[:] = link
    return out


def _chain_velocity(
    seen: list[_Frame], pred_f: IntArray, pred: IntArray, cur: _Frame
) -> FloatArray:
    """Velocity of each hypothesis of the frame ``cur`` from its predecessor (zero if none):
    what the next frames' gates bring it forward by."""
    v = np.zeros((len(cur.xy), 2))
    for f in np.unique(pred_f[pred_f >= 0]).tolist():
        dt = cur.t_s - seen[f].t_s
        has = pred_f == f
        if dt > 0:
            v[has] = (cur.xy[has] - seen[f].xy[pred[has]]) / dt
    return v


@dataclass(frozen=True, slots=True, kw_only=True)
class ChainMotion:
    age_s: float
    velocity_mps: FloatArray  # (2,), NaN when the chain spans no time
    heading_rad: float | None  # None: too slow to tell (the box yaw stands)
    turn_rate_rad_s: float


def compute_chain_motion(
    track: FloatArray, now: tuple[float, ...], cfg: TemporalConfig | None = None
) -> ChainMotion:
    """Age, velocity, heading and turn rate of a chain ``track`` (M, 3) ending at ``now``
    (t_s, x_m, y_m: three numbers); see the module docstring."""
    cfg = cfg or _DEFAULT
    full = np.empty((len(track) + 1, 3))
    full[:-1], full[-1] = track, now
    pts = full[-(cfg.fit_points + 1) :]
    t = pts[:, 0] - now[0]
    velocity = np.full(2, np.nan)
    heading = None
    # means as sum / count (ndarray.mean's own arithmetic, without its Python overhead)
    tc = t - np.add.reduce(t) / len(t)
    if (den := float(tc @ tc)) > 0:  # least-squares slope (np.polyfit's, without its overhead)
        xy = pts[:, 1:]
        velocity = tc @ (xy - np.add.reduce(xy, axis=0) / len(xy)) / den
        vx, vy = velocity.tolist()
        if math.hypot(vx, vy) >= cfg.min_heading_speed_mps:
            heading = math.atan2(vy, vx)
    return ChainMotion(
        age_s=now[0] - float(track[0, 0]) if len(track) else 0.0,
        velocity_mps=velocity,
        heading_rad=heading,
        turn_rate_rad_s=_turn_rate(full.tolist(), cfg),
    )


def _turn_rate(full: list[list[float]], cfg: TemporalConfig) -> float:
    """Heading change of the chain rows ``full`` (t_s, x_m, y_m), see the module docstring."""
    if len(full) < 3:
        return 0.0
    mid = len(full) // 2
    (t0, x0, y0), (tm, xm, ym), (t1, x1, y1) = full[0], full[mid], full[-1]
    d_old, d_new = (xm - x0, ym - y0), (x1 - xm, y1 - ym)
    if min(math.hypot(*d_old), math.hypot(*d_new)) < cfg.min_turn_displacement_m:
        return 0.0
    turn = math.atan2(d_new[1], d_new[0]) - math.atan2(d_old[1], d_old[0])
    turn = (turn + math.pi) % (2 * math.pi) - math.pi
    span = ((t1 + tm) - (tm + t0)) / 2
    return turn / span if span > 0 else 0.0
