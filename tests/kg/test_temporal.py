"""Temporal links: predecessors by track id or gated association, and the chain's motion."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gmark_rdf.kg import build_kg
from gmark_rdf.kg.temporal import compute_chain_motion
from gmark_rdf.scene import parse_scene
from tests.conftest import agent, obs, scene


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
            agent("ego", "ego", observations=[obs("e1", 20.0, 0.1)]),
            agent("cav1", x=-20.0, observations=[obs("p1", 20.0, -0.1, track_id="pt")]),
        ],
        history=past,
    )
    kg = build_kg(parse_scene(now))
    assert len(kg) == 1 and kg.temporal.predecessor.tolist() == [0]
    assert kg.temporal.track_velocity_mps[0] == pytest.approx([10.0, 0.0])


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
