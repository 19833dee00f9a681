"""Stage 2b, temporal links: every hypothesis of the current frame linked to its predecessor in
the scene's history, and the motion its chain of predecessors implies.

Each history frame (oldest first) is associated exactly as the current frame is
(``kg.associate``), giving that frame's hypotheses. The hypotheses of frame f are linked to
earlier ones, one-to-one, each to a *chain end* (a hypothesis no newer one has taken yet):

1. **by track id** where detections carry one: h and p share an (agent, track id) among their
   supporting detections — each agent's own tracker already decided these are one object. p
   may be in frame f − 1 or, bridging the frames in which every CAV missed the object, in an
   older frame at most ``max_gap_s`` older than f − 1; the newest frame first, then the most
   shared ids, then the nearer pair. Found through an index of the window's chain ends by
   track id, so a long, dense history costs each frame its track ids. (Letting a chain carry
   every id its members had — the ego's track continuing a chain the partner's track held
   while the ego missed the object — was measured and dropped: with the heads retrained and
   NQ5's threshold fixed at 0.75, NQ5 L2 2.40 -> 2.42 m real, 3.07 -> 3.31 m simulated);
2. **gated** otherwise, against frame f − 1 only: same class and
   ‖x_h − (x_p + v_p Δt)‖ < ε(class) + s_max(class) Δt, greedy by distance (v_p: p's own chain
   velocity when it has one, else zero, so the allowance s_max Δt covers what p may have moved;
   s_max = ``max_speed_mps``). Not across a gap: there the allowance grows to metres in which
   clutter and new objects would be taken for the missed one (measured with gated bridges,
   simulated val split NQ3 F1 0.282 -> 0.269, NQ5 L2 3.23 -> 3.47 m).

Without bridges one missed detection restarted a chain, and its velocity came from 0.1 s of
position noise.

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
    index: _TrackIndex = {}
    for hist in scene.history:
        past_ev = build_local_evidence(
            Scene(scene_id=scene.scene_id, coordinates=scene.coordinates, current=hist)
        )
        cur = _Frame.of(past_ev, associate(past_ev, assoc), hist.timestamp_s)
        pred_f, pred = _link_back(seen, index, cur, gates, slack, cfg.max_gap_s)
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
        _index_frame(index, len(seen), cur)
        seen.append(cur)
    now = _Frame.of(ev, hyps, scene.timestamp_s)
    predecessor_frame, predecessor = _link_back(seen, index, now, gates, slack, cfg.max_gap_s)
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


#: (agent id, track id) -> the chain ends carrying it, (frame, hypothesis), newest last
_TrackIndex = dict[tuple[str, str], list[tuple[int, int]]]


def _link_back(
    seen: list[_Frame],
    index: _TrackIndex,
    cur: _Frame,
    gates: FloatArray,
    slack: FloatArray,
    max_gap_s: float,
) -> tuple[IntArray, IntArray]:
    """(frame index into ``seen``, hypothesis index) of the predecessor of every hypothesis of
    ``cur``, -1 if none (see the module docstring): by track id among the chain ends of the
    window (``index``, pruned here of ends taken or out of the window), the newest frame
    first; then the gate against the previous frame. Marks the predecessors taken."""
    n = len(cur.xy)
    pred_f = np.full(n, -1, dtype=np.int64)
    pred = np.full(n, -1, dtype=np.int64)
    if not seen:
        return pred_f, pred
    newest = len(seen) - 1
    oldest_s = seen[newest].t_s - max_gap_s * (1 + 1e-9)  # 1e-9: 9.8 - 9.7 > 0.1 in floats
    cur_cls = cur.cls.tolist()
    # 1. shared track ids: newest frame first, then most shared, then nearest
    found: list[tuple[int, int, float, int, int]] = []  # (-frame, -shared, gap, i, j)
    for i, ti in enumerate(cur.tracks):
        shared: dict[tuple[int, int], int] = {}
        for t in ti:
            ends = index.get(t)
            if not ends:
                continue
            ends[:] = [(f, j) for f, j in ends if not seen[f].taken[j] and (
                f == newest or seen[f].t_s >= oldest_s)]
            for end in ends:
                shared[end] = shared.get(end, 0) + 1
        for (f, j), k in shared.items():
            if seen[f].cls[j] == cur_cls[i]:
                gap = math.hypot(*(cur.xy[i] - seen[f].xy[j]).tolist())
                found.append((-f, -k, gap, i, j))
    for neg_f, _, _, i, j in sorted(found):
        f = -neg_f
        if pred[i] < 0 and not seen[f].taken[j]:
            pred_f[i], pred[i] = f, j
            seen[f].taken[j] = True
    # 2. gated by position against the previous frame, brought forward by the chain velocity
    prev = seen[newest]
    open_i, free_j = np.flatnonzero(pred < 0), np.flatnonzero(~prev.taken)
    if len(open_i) and len(free_j):
        link = _gate(prev, cur, open_i, free_j, gates, slack)
        hit = link >= 0
        i_hit, j_hit = open_i[hit], free_j[link[hit]]
        pred_f[i_hit], pred[i_hit] = newest, j_hit
        prev.taken[j_hit] = True
    return pred_f, pred


def _index_frame(index: _TrackIndex, f: int, frame: _Frame) -> None:
    """Add frame ``f``'s hypotheses to ``index`` under every track id of their support."""
    for j, tj in enumerate(frame.tracks):
        for t in tj:
            index.setdefault(t, []).append((f, j))


def _gate(
    prev: _Frame,
    cur: _Frame,
    rows: IntArray,
    cols: IntArray,
    gates: FloatArray,
    slack: FloatArray,
) -> IntArray:
    """Predecessor among ``prev``'s hypotheses ``cols`` (a position in ``cols``, -1 if none) of
    each of ``cur``'s hypotheses ``rows``, one-to-one: same class and within the gate of the
    predecessor brought forward by its chain velocity, greedy by distance."""
    out = np.full(len(rows), -1, dtype=np.int64)
    dt = cur.t_s - prev.t_s
    xy, cls = cur.xy[rows], cur.cls[rows]
    predicted = prev.xy[cols] + prev.velocity[cols] * dt
    d = np.hypot(xy[:, None, 0] - predicted[:, 0], xy[:, None, 1] - predicted[:, 1])
    limit = gates[cls] + slack[cls] * dt
    ok = (cls[:, None] == prev.cls[cols]) & (d < limit[:, None])
    gi, gj = ok.nonzero()
    order = np.lexsort((gj, gi, d[gi, gj]))  # by distance, then (i, j)
    taken: set[int] = set()
    for i, j in zip(gi[order].tolist(), gj[order].tolist(), strict=True):
        if out[i] < 0 and j not in taken:
            out[i] = j
            taken.add(j)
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
