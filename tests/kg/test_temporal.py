"""Temporal links: predecessors by track id or gated association, and the chain's motion."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gmark_rdf.kg import build_kg
from gmark_rdf.kg.config import KGConfig, TemporalConfig
from gmark_rdf.kg.temporal import compute_chain_motion
from gmark_rdf.scene import parse_scene
from tests.conftest import agent, moving_scene, obs, scene


def frame(t: float, observations: list[dict], partner: list[dict] | None = None) -> dict:
    agents = [agent("ego", "ego", observations=observations)]
    if partner is not None:
        agents.append(agent("cav1", x=-20.0, observations=partner))
    return {"timestamp_s": t, "coordinates": "ego", "agents": agents}


def test_a_car_at_constant_velocity_is_linked_through_every_frame():
    # 10 m/s along +x, 0.1 s frames, same ego track id; a parked car with no track id
    past = [
        frame(9.6 + 0.1 * k, [obs("a", 4.0 + k, 0.0, track_id="t1"), obs("b", 30.0, 3.5)])
        for k in range(4)
    ]
    now = scene(
        [agent("ego", "ego", observations=[obs("a", 8.0, 0.0, track_id="t1"),
                                           obs("b", 30.0, 3.5)])],
        history=past,
    )
    kg = build_kg(parse_scene(now))
    tl = kg.temporal
    assert [len(c) for c in (tl.chain(0), tl.chain(1))] == [4, 4]
    assert tl.age_s == pytest.approx([0.4, 0.4])
    assert tl.track_velocity_mps[0] == pytest.approx([10.0, 0.0])
    assert tl.track_velocity_mps[1] == pytest.approx([0.0, 0.0], abs=1e-9)
    assert tl.heading_rad[0] == pytest.approx(0.0)
    assert kg.velocity_mps[0] == pytest.approx([10.0, 0.0])  # no reported velocity: the chain's
    assert kg.history_xy[0][:, 1].tolist() == pytest.approx([4.0, 5.0, 6.0, 7.0])


def test_track_ids_win_over_distance_and_links_are_one_to_one():
    # two cars 1.5 m apart; the ego's tracker says they swapped places since the last frame
    past = [frame(9.9, [obs("a", 10.0, 0.0, track_id="A"), obs("b", 11.5, 0.0, track_id="B")])]
    now = scene(
        [agent("ego", "ego", observations=[obs("a", 11.5, 0.0, track_id="A"),
                                           obs("b", 10.0, 0.0, track_id="B")])],
        history=past,
    )
    tl = build_kg(parse_scene(now)).temporal
    assert tl.predecessor.tolist() == [0, 1]


def test_gated_links_need_the_same_class_and_a_plausible_distance():
    # no track ids: the car moved 1.5 m (linked), the pedestrian 3 m in 0.1 s (too fast, not
    # linked), a truck appears where a car was (other class, not linked)
    past = [frame(9.9, [obs("c", 10.0, 0.0), obs("p", 20.0, 5.0, cls="pedestrian"),
                        obs("t", 40.0, -3.5)])]
    now = scene(
        [agent("ego", "ego", observations=[obs("c", 11.5, 0.0),
                                           obs("p", 23.0, 5.0, cls="pedestrian"),
                                           obs("t", 40.0, -3.5, cls="truck")])],
        history=past,
    )
    tl = build_kg(parse_scene(now)).temporal
    assert tl.predecessor.tolist() == [0, -1, -1]
    assert tl.age_s.tolist() == pytest.approx([0.1, 0.0, 0.0])
    assert np.isnan(tl.track_velocity_mps[1]).all()


def test_partner_detections_of_the_same_car_are_one_chain():
    # frame 1: only the partner saw the car; now both do: the fused hypothesis continues it
    past = [frame(9.9, [], partner=[obs("p1", 19.0, 0.0, track_id="pt")])]
    now = scene(
        [
            agent("ego", "ego", observations=[obs("e1", 20.0, 0.0)]),
            agent("cav1", x=-20.0, observations=[obs("p1", 20.0, 0.0, track_id="pt")]),
        ],
        history=past,
    )
    kg = build_kg(parse_scene(now))
    assert len(kg) == 1 and kg.temporal.predecessor.tolist() == [0]
    assert kg.temporal.track_velocity_mps[0] == pytest.approx([10.0, 0.0])


def _car_missed_at(missed: set[float], track_id: str | None = None) -> dict:
    """A car at 10 m/s along +x seen by the ego at 9.6 … 10.0 s, except at the times
    ``missed``; a parked car beside it is seen every frame."""
    def seen(t: float) -> list[dict]:
        ids = {} if track_id is None else {"track_id": track_id}
        car = [] if t in missed else [obs("a", 4.0 + 10 * (t - 9.6), 0.0, **ids)]
        return [*car, obs("b", 30.0, 3.5)]

    past = [frame(round(9.6 + 0.1 * k, 1), seen(round(9.6 + 0.1 * k, 1))) for k in range(4)]
    return scene([agent("ego", "ego", observations=seen(10.0))], history=past)


def test_a_chain_bridges_the_frames_that_missed_its_object():
    # missed at 9.8 and 9.9 s: by its track id the car now continues its 9.7 s state, 0.2 s
    # older than the previous frame
    now = parse_scene(_car_missed_at({9.8, 9.9}, "t1"))
    tl = build_kg(now).temporal
    assert [tl.frames[f].t_s for f, _ in tl.chain(0)] == pytest.approx([9.7, 9.6])
    assert tl.age_s[0] == pytest.approx(0.4)
    assert tl.track_velocity_mps[0] == pytest.approx([10.0, 0.0])
    assert len(tl.chain(1)) == 4  # the parked car, seen every frame
    # with no gap allowed the chain restarts: no predecessor, no velocity
    tight = build_kg(now, KGConfig(temporal=TemporalConfig(max_gap_s=0.0))).temporal
    assert tight.chain(0) == [] and np.isnan(tight.track_velocity_mps[0]).all()
    # a gap longer than max_gap_s is not bridged
    short = build_kg(now, KGConfig(temporal=TemporalConfig(max_gap_s=0.15))).temporal
    assert short.chain(0) == []
    # without a track id the gate links only consecutive frames: no bridge
    untracked = build_kg(parse_scene(_car_missed_at({9.8, 9.9}))).temporal
    assert untracked.chain(0) == [] and len(untracked.chain(1)) == 4


def test_a_track_id_across_a_gap_wins_over_the_gate_in_the_previous_frame():
    # the car (t1) at 9.7 s, missed at 9.8 and 9.9 s, where a false positive (its own id) lies
    # 1 m from where the car now is: the car continues its own track, not the clutter
    past = [
        frame(9.7, [obs("a", 10.0, 0.0, track_id="t1")]),
        frame(9.8, []),
        frame(9.9, [obs("fp", 12.0, 0.0, track_id="fp1")]),
    ]
    now = parse_scene(scene([agent("ego", "ego", observations=[obs("a", 13.0, 0.0,
                                                                   track_id="t1")])],
                            history=past))
    tl = build_kg(now).temporal
    assert [tl.frames[f].t_s for f, _ in tl.chain(0)] == pytest.approx([9.7])
    assert tl.track_velocity_mps[0] == pytest.approx([10.0, 0.0])


def test_a_bridge_takes_only_a_chain_end_no_newer_frame_continued():
    # track t1 seen at 9.8 s; at 9.9 s the partner's track p1 continues it (shared position, no
    # shared id: the gate links it); now the ego sees t1 again and p1 goes on: t1 may not take
    # the 9.8 s state, which p1's chain continued, and is linked to nothing
    past = [
        frame(9.8, [obs("a", 10.0, 0.0, track_id="t1")]),
        frame(9.9, [], partner=[obs("c", 11.0, 0.0, track_id="p1")]),
    ]
    now = parse_scene(scene([agent("ego", "ego", observations=[obs("m", 30.0, 0.0,
                                                                   track_id="t1")]),
                             agent("cav1", x=-20.0, observations=[obs("n", 12.0, 0.0,
                                                                      track_id="p1")])],
                            history=past))
    tl = build_kg(now).temporal
    chains = [[(tl.frames[f].t_s) for f, _ in tl.chain(k)] for k in range(2)]
    assert sorted(map(len, chains)) == [0, 2]  # one continues c (and a), the other nothing
    members = [fj for k in range(2) for fj in tl.chain(k)]
    assert len(members) == len(set(members))  # links stay one-to-one


def test_turn_rate_of_a_circle():
    # 10 m/s on a circle of radius 50 m: 0.2 rad/s, positive turning from +x toward +y
    w, r = 0.2, 50.0
    ts = np.arange(0.0, 1.01, 0.1)
    pts = np.stack([ts, r * np.sin(w * ts), r * (1 - np.cos(w * ts))], axis=1)
    m = compute_chain_motion(pts[:-1], tuple(pts[-1]))
    assert m.turn_rate_rad_s == pytest.approx(w, rel=0.02)
    assert m.age_s == pytest.approx(1.0)
    assert m.heading_rad == pytest.approx(math.atan2(*m.velocity_mps[::-1]))


def test_a_scene_without_history_has_no_links():
    kg = build_kg(parse_scene(scene([agent("ego", "ego", observations=[obs("a", 5.0, 0.0)])])))
    assert kg.temporal.predecessor.tolist() == [-1] and kg.temporal.frames == ()
    assert np.isnan(kg.velocity_mps).all() and kg.temporal.age_s.tolist() == [0.0]


def _reference_link_back(seen, index, cur, gates, slack, max_gap_s):
    """The linker's rule written pair by pair (every chain end of every frame compared, sorted
    by the rule's keys, no index): what ``temporal._link_back`` must give exactly."""
    n = len(cur.xy)
    pred_f, pred = np.full(n, -1, dtype=np.int64), np.full(n, -1, dtype=np.int64)
    if not seen:
        return pred_f, pred
    newest = len(seen) - 1
    pairs = []
    for f, frame in enumerate(seen):
        if f < newest and seen[newest].t_s - frame.t_s > max_gap_s * (1 + 1e-9):
            continue
        for i, ti in enumerate(cur.tracks):
            for j, tj in enumerate(frame.tracks):
                shared = len(ti & tj)
                if shared and not frame.taken[j] and cur.cls[i] == frame.cls[j]:
                    gap = float(np.hypot(*(cur.xy[i] - frame.xy[j])))
                    pairs.append((-f, -shared, gap, i, j))
    for neg_f, _, _, i, j in sorted(pairs):
        if pred[i] < 0 and not seen[-neg_f].taken[j]:
            pred_f[i], pred[i] = -neg_f, j
            seen[-neg_f].taken[j] = True
    prev = seen[newest]
    dt = cur.t_s - prev.t_s
    predicted = prev.xy + prev.velocity * dt
    d = np.hypot(cur.xy[:, None, 0] - predicted[:, 0], cur.xy[:, None, 1] - predicted[:, 1])
    ok = (cur.cls[:, None] == prev.cls) & (d < (gates[cur.cls] + slack[cur.cls] * dt)[:, None])
    for i, j in sorted(zip(*ok.nonzero(), strict=True), key=lambda p: (d[p], p)):
        if pred[i] < 0 and not prev.taken[j]:
            pred_f[i], pred[i] = newest, j
            prev.taken[j] = True
    return pred_f, pred


@pytest.mark.parametrize("seed", range(40))
def test_the_indexed_linker_links_exactly_as_the_pairwise_rule(monkeypatch, seed):
    """Track ids found through the index of the window's chain ends, gated pairs ordered by one
    lexsort: the same predecessors and chain motion, bit for bit, as comparing every pair (on a
    0.5 m grid every other seed, so equal distances test the tie order; every other seed with
    history frames only 0.05 s apart, so bridges reach several frames back)."""
    from gmark_rdf.kg import temporal

    raw = moving_scene(seed, n_frames=8, grid_m=0.5 if seed % 2 else 0.0)
    if seed % 4 >= 2:
        for k, h in enumerate(raw["history"]):
            h["timestamp_s"] = round(10.0 - 0.05 * (len(raw["history"]) - k), 3)
    scene_ = parse_scene(raw)
    fast = build_kg(scene_).temporal
    monkeypatch.setattr(temporal, "_link_back", _reference_link_back)
    ref = build_kg(scene_).temporal
    for a, b in zip(fast.frames, ref.frames, strict=True):
        assert a.predecessor_frame.tolist() == b.predecessor_frame.tolist()
        assert a.predecessor.tolist() == b.predecessor.tolist()
    assert fast.predecessor_frame.tolist() == ref.predecessor_frame.tolist()
    assert fast.predecessor.tolist() == ref.predecessor.tolist()
    for name in ("age_s", "track_velocity_mps", "heading_rad", "turn_rate_rad_s"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(ref, name))
    assert all(map(np.array_equal, fast.track_xy, ref.track_xy))


def test_the_moving_scenes_link_by_track_id_and_by_gate():
    linked = [build_kg(parse_scene(moving_scene(s))).temporal for s in range(40)]
    assert sum(int((t.predecessor >= 0).sum()) for t in linked) > 300
    assert any(len(c) >= 5 for t in linked for c in t.track_xy)
    # and bridge missed frames: predecessors more than one frame back
    n = len(linked[0].frames)
    bridges = sum(
        int(((fr.predecessor_frame >= 0) & (fr.predecessor_frame < f - 1)).sum())
        for t in linked for f, fr in enumerate((*t.frames, t))
    )
    assert n == 5 and bridges > 20


@pytest.mark.parametrize("seed", range(20))
def test_the_chain_velocity_is_the_least_squares_slope(seed):
    """Over the last fit_points positions and the current one (np.polyfit's slope)."""
    rng = np.random.default_rng(seed)
    m = int(rng.integers(1, 9))
    t = np.sort(rng.uniform(0.0, 0.9, m))
    track = np.column_stack([t, rng.normal(0, 3, (m, 2)).cumsum(axis=0)])
    now = (1.0, *rng.normal(0, 3, 2))
    got = compute_chain_motion(track, now)
    pts = np.vstack([track[-5:], [now]])
    want = [np.polyfit(pts[:, 0], pts[:, c], 1)[0] for c in (1, 2)]
    assert got.velocity_mps == pytest.approx(want, rel=1e-9, abs=1e-9)
    assert got.age_s == pytest.approx(1.0 - t[0])
