"""The V2X evidence message: round trips (exact on the kits' millimetre grid, within half a
step elsewhere), refusals naming the message and field, truncation and fuzzing."""

from __future__ import annotations

import base64
import copy
import json
import math
import random

import pytest

from gmark_rdf.comm.codec import MAX_MESSAGE_BYTES, decode_message, encode_agent
from gmark_rdf.comm.envelope import (
    message_set_to_scene,
    scene_to_message_set,
    station_id,
)
from gmark_rdf.errors import MessageError
from gmark_rdf.scene import parse_scene
from tests.conftest import agent, obs, random_scene, scene


def _grid_scene() -> dict:
    """A 2-CAV scene on the kits' grid (mm, 0.001 rad, 0.001), with a lagging partner, track
    ids, flags, an unconventional id and history."""
    ego = agent("ego", "ego", observations=[
        {**obs("ego/0", 20.5, -0.1, confidence=0.913), "velocity_mps": [7.9, 0.1],
         "track_id": "ego-t17", "yaw_rad": 0.02, "z_m": -1.084},
        {**obs("odd id", 33.25, 4.004, cls="pedestrian"), "flags": ["clutter", "mine"]},
    ])
    ego["planned_trajectory"] = [[4.3, 0.1], [8.6, 0.2], [12.9, 0.3]]
    ego["velocity_mps"] = [8.5, 0.0]
    partner = agent("cav1", "partner", x=-23.803, y=5.981, yaw=-0.192, observations=[
        {**obs("cav1/0", -1.005, 0.11), "track_id": "cav1-fp12-0",
         "flags": ["ground_truth_box", "partner_pose_estimated"], "velocity_mps": [13.385, -0.313]},
    ])
    partner["timestamp_s"] = 4.8
    partner["velocity_mps"] = [13.185, -3.008]
    partner["sensor_range_m"] = 72.0
    now = scene([ego, partner], scene_id="grid-1", timestamp_s=4.9)
    old = copy.deepcopy({"timestamp_s": 4.4, "agents": [ego, partner]})
    old["agents"][1]["timestamp_s"] = 4.3
    now["history"] = [old]
    return now


def test_round_trip_is_exact_on_the_grid():
    raw = _grid_scene()
    back = message_set_to_scene(scene_to_message_set(raw))
    a, b = parse_scene(raw), parse_scene(back)
    for fa, fb in zip((*a.history, a.current), (*b.history, b.current), strict=True):
        assert fa.timestamp_s == fb.timestamp_s
        for x, y in zip(fa.agents, fb.agents, strict=True):
            assert (x.agent_id, x.role, x.pose, x.velocity_mps, x.sensor_range_m) == (
                y.agent_id, y.role, y.pose, y.velocity_mps, y.sensor_range_m)
            assert (x.timestamp_s, x.latency_s, x.trajectory_dt_s) == (
                y.timestamp_s, y.latency_s, y.trajectory_dt_s)
            assert x.planned_trajectory.tolist() == y.planned_trajectory.tolist()
            assert x.observations == y.observations  # ids, track ids, flags, every number


def test_agent_coordinates_round_trip_within_half_a_step():
    raw = random_scene(7, 3, 12)
    raw["coordinates"] = "agent"  # the same numbers read in each agent's frame
    a = parse_scene(raw)
    b = parse_scene(message_set_to_scene(scene_to_message_set(raw)))
    for x, y in zip(a.observations, b.observations, strict=True):
        assert (x.obs_id, x.cls, x.track_id) == (y.obs_id, y.cls, y.track_id)
        assert math.hypot(x.x_m - y.x_m, x.y_m - y.y_m) <= 0.71e-3
        assert abs(x.confidence - y.confidence) <= 0.5e-4
        assert abs(math.remainder(x.yaw_rad - y.yaw_rad, math.tau)) <= 0.5e-4 + 1e-12


def _partner_message(raw: dict) -> bytes:
    env = scene_to_message_set(raw)
    return base64.b64decode(env["frames"][-1]["messages"][1])


def _with_message(raw: dict, data: bytes) -> dict:
    env = scene_to_message_set(raw)
    env["frames"][-1]["messages"][1] = base64.b64encode(data).decode()
    return env


def test_every_truncation_is_refused_naming_the_message():
    raw = _grid_scene()
    data = _partner_message(raw)
    for n in range(len(data)):
        with pytest.raises(MessageError) as err:
            message_set_to_scene(_with_message(raw, data[:n]))
        assert err.value.problems[0].pointer.startswith("/frames/1/messages/1")
        if n >= 7:
            assert f"station {station_id('cav1')}" in str(err.value)


def test_trailing_bytes_and_oversize_are_refused():
    data = _partner_message(_grid_scene())
    with pytest.raises(MessageError, match="malformed") as err:
        decode_message(data + b"\0", "/frames/0/messages/1")
    assert "trailing" in err.value.problems[0].expected
    with pytest.raises(MessageError, match="too long"):
        decode_message(data + bytes(MAX_MESSAGE_BYTES), "/m")


def test_wrong_version_is_refused():
    data = bytearray(_partner_message(_grid_scene()))
    data[0] ^= 0b0000_0001  # a bit of protocolVersion (bits 2..9)
    with pytest.raises(MessageError, match="unsupported version") as err:
        decode_message(bytes(data), "/frames/0/messages/1")
    assert err.value.problems[0].pointer == "/frames/0/messages/1/header/protocolVersion"


def test_malformed_value_names_the_field():
    data = bytearray(_partner_message(_grid_scene()))
    # the class enumeration of the first object sits right after its id; flip bits until a
    # value out of the enumeration appears — any refusal must name a field under the message
    refusals = 0
    for i in range(16, len(data)):
        bad = bytearray(data)
        bad[i] ^= 0xFF
        try:
            decode_message(bytes(bad), "/m")
        except MessageError as exc:
            refusals += 1
            assert exc.problems[0].pointer.startswith("/m")
    assert refusals > 0


def test_fuzz_random_bytes_never_crash():
    rng = random.Random(12)
    base = _partner_message(_grid_scene())
    for _ in range(3000):
        if rng.random() < 0.5:
            data = bytes(rng.getrandbits(8) for _ in range(rng.randrange(0, 120)))
        else:
            data = bytearray(base)
            for _ in range(rng.randrange(1, 6)):
                data[rng.randrange(len(data))] = rng.getrandbits(8)
            data = bytes(data)
        try:
            decode_message(data, "/m")
        except MessageError as exc:
            assert exc.problems and exc.problems[0].pointer.startswith("/m")


def test_a_frame_is_never_half_applied():
    raw = _grid_scene()
    env = _with_message(raw, _partner_message(raw)[:20])
    with pytest.raises(MessageError):
        message_set_to_scene(env)  # the ego's good message does not make a scene alone


def test_values_a_message_cannot_carry_are_refused_at_encoding():
    raw = _grid_scene()
    raw["agents"][1]["observations"][0]["length_m"] = 70.0
    with pytest.raises(MessageError) as err:
        scene_to_message_set(raw)
    assert err.value.problems[0].pointer == "/agents/1/observations/0/length_m"
    a = agent("ego", "ego")
    a["timestamp_s"] = -1.0
    with pytest.raises(MessageError, match="cannot be sent"):
        encode_agent(a, 0.0, 1, "ego", "/agents/0")


def test_envelope_problems_are_named():
    env = scene_to_message_set(_grid_scene())
    env["version"] = 2
    env["frames"][0]["messages"][0] = "not base64!"
    with pytest.raises(MessageError) as err:
        message_set_to_scene(env)
    assert [p.pointer for p in err.value.problems] == ["/version"]
    env["version"] = 1
    with pytest.raises(MessageError, match="not base64"):
        message_set_to_scene(env)


def test_a_frame_without_the_ego_is_refused():
    env = scene_to_message_set(_grid_scene())
    env["ego_station_id"] = 7
    with pytest.raises(MessageError, match="no message of the ego station 7"):
        message_set_to_scene(env)


def test_scene_problems_point_at_the_message():
    raw = _grid_scene()
    env = scene_to_message_set(raw)
    env["frames"][1]["timestamp_s"] = 4.0  # older than the history frame
    with pytest.raises(MessageError) as err:
        message_set_to_scene(env)
    assert [p.pointer for p in err.value.problems] == [
        "/frames/1/messages/0/management/referenceTime",  # later than its frame's time
        "/frames/1/messages/1/management/referenceTime",
        "/frames/0/timestamp_s"]  # the older frame is not older than the current one
    assert json.dumps(err.value.to_dict())


def _replace_partner(env: dict, frame: int, partner: dict) -> dict:
    t = env["frames"][frame]["timestamp_s"]
    data = encode_agent(partner, t, station_id("cav1"), "ego", "/agents/1")
    env["frames"][frame]["messages"][1] = base64.b64encode(data).decode()
    return env


def test_a_decoded_scene_problem_names_the_message_its_station_and_the_message_field():
    """Each scene-contract problem of the decoded scene is at the message and the message's own
    field (gmark-v2x.asn), and the error names the message and its station."""
    raw = _grid_scene()
    partner = copy.deepcopy(raw["agents"][1])
    partner["observations"] = [obs("cav1/0", 10.0, 1.0), obs("cav1/0", 12.0, 1.0)]
    env = _replace_partner(scene_to_message_set(raw), 1, partner)
    with pytest.raises(MessageError) as err:
        message_set_to_scene(env)
    assert [p.pointer for p in err.value.problems] == [
        "/frames/1/messages/1/perceivedObjects/objects/1/objectId"]
    assert f"/frames/1/messages/1 (station {station_id('cav1')}, 'cav1')" in str(err.value)
    assert "objectId" in str(err.value)


def test_a_problem_found_after_decoding_is_a_message_refusal_too():
    """Latency compensation (found while parsing, after the contract's checks) moves positions
    past 1 km: the message time is to blame, named at the message, not at /agents/1."""
    env = scene_to_message_set(_grid_scene())
    env["frames"][1]["timestamp_s"] = 300.0  # the messages are ~295 s old: km at 8-13 m/s
    with pytest.raises(MessageError) as err:
        message_set_to_scene(env)
    pointers = [p.pointer for p in err.value.problems]
    assert "/frames/1/messages/1/management/referenceTime" in pointers
    assert all(p.endswith("/management/referenceTime") for p in pointers)
    assert "station " in str(err.value)


def test_envelope_fields_keep_their_envelope_pointer():
    env = scene_to_message_set(_grid_scene())
    env["scene_id"] = "no spaces allowed"
    with pytest.raises(MessageError) as err:
        message_set_to_scene(env)
    assert [p.pointer for p in err.value.problems] == ["/scene_id"]
