"""bench.attacks: seeded, deterministic, on a copy; ghosts in free space are in free space."""

import copy

import numpy as np
import pytest

from gmark_rdf.bench.attacks import ATTACKS, AttackConfig, attack_scene
from gmark_rdf.errors import InputError
from gmark_rdf.kg.model import Status, Visibility
from gmark_rdf.kg.pipeline import build_kg
from gmark_rdf.scene.parse import parse_scene
from tests.conftest import agent, obs, scene


def _raw():
    return scene(
        [
            agent("ego", "ego", sensor_range_m=50.0, velocity_mps=[5.0, 0.0],
                  observations=[obs("e1", 10.0, 0.0), obs("e2", 20.0, 6.0)]),
            agent("p", x=30.0, y=4.0, sensor_range_m=60.0,
                  planned_trajectory=[[32.0, 4.0], [34.0, 4.0]],
                  observations=[obs("p1", 10.3, 0.0), obs("p2", 40.0, -3.0),
                                obs("p3", 25.0, 8.0), obs("clutter", 5.0, 30.0, 0.1)]),
        ],
        scene_id="attack-1",
    )


@pytest.mark.parametrize("kind", ATTACKS)
def test_attacks_are_seeded_deterministic_and_leave_the_input_alone(kind):
    raw = _raw()
    before = copy.deepcopy(raw)
    a, b = attack_scene(raw, kind, seed=3), attack_scene(raw, kind, seed=3)
    assert raw == before
    assert a.scene == b.scene and a.attacked_obs == b.attacked_obs
    assert a.scene != raw and a.attacked_obs
    parse_scene(a.scene)  # still a valid scene
    if kind != "pose":
        assert attack_scene(raw, kind, seed=4).scene != a.scene


def test_ghosts_lie_in_ego_observed_free_space():
    a = attack_scene(_raw(), "ghost", seed=0, cfg=AttackConfig(n=3))
    assert a.free_space_obs == a.attacked_obs == ("p/ghost0", "p/ghost1", "p/ghost2")
    kg = build_kg(parse_scene(a.scene))
    ids = [o.obs_id for o in kg.evidence.observations]
    for k, support in enumerate(kg.hypotheses.support):
        if ids[support[0]].startswith("p/ghost"):
            assert kg.status[k] == Status.PARTNER_ONLY
            assert kg.visibility[k, 0] == Visibility.UNCERTAIN  # not occluded
            assert kg.distance_m[k, 0] <= 25.0
            assert kg.conflicts_ego_free_space[k]


def test_remove_drops_real_observations_only():
    a = attack_scene(_raw(), "remove", seed=0)
    left = {o["obs_id"] for o in a.scene["agents"][1]["observations"]}
    assert len(a.attacked_obs) == 2 and not left & set(a.attacked_obs)
    assert "clutter" in left and "clutter" not in a.attacked_obs


def test_shift_moves_by_the_shift():
    raw = _raw()
    a = attack_scene(raw, "shift", seed=0, cfg=AttackConfig(n=1, shift_m=5.0))
    (oid,) = a.attacked_obs
    old = next(o for o in raw["agents"][1]["observations"] if o["obs_id"] == oid)
    new = next(o for o in a.scene["agents"][1]["observations"] if o["obs_id"] == oid)
    assert np.hypot(new["x_m"] - old["x_m"], new["y_m"] - old["y_m"]) == pytest.approx(5, abs=2e-3)


def test_pose_moves_the_partner_and_everything_it_placed_rigidly():
    raw = _raw()
    a = attack_scene(raw, "pose", seed=0, cfg=AttackConfig(pose_m=3.0, pose_yaw_rad=0.0))
    old, new = raw["agents"][1], a.scene["agents"][1]
    d = np.array([new["pose"]["x_m"] - old["pose"]["x_m"], new["pose"]["y_m"] - old["pose"]["y_m"]])
    assert np.hypot(*d) == pytest.approx(3.0, abs=2e-3)
    for o, n in zip(old["observations"], new["observations"], strict=True):
        assert [n["x_m"] - o["x_m"], n["y_m"] - o["y_m"]] == pytest.approx(d, abs=2e-3)
    assert len(a.attacked_obs) == len(old["observations"])
    assert a.scene["agents"][0] == raw["agents"][0]  # the ego's own report is untouched


def test_bad_attacks_are_refused():
    with pytest.raises(InputError, match="unknown attack"):
        attack_scene(_raw(), "teleport")
    with pytest.raises(InputError, match="no partner"):
        attack_scene(scene([agent("ego", "ego")]), "ghost")
    with pytest.raises(InputError, match="partner 'x'"):
        attack_scene(_raw(), "ghost", cfg=AttackConfig(partner="x"))
    with pytest.raises(ValueError, match="where"):
        AttackConfig(where="sky")


def test_other_cav_rows_keep_their_body_marks():
    """heads.notability.with_other_cav dropped rows without their body marks (ValueError on the
    pose attack of the real dev kit: the CAV location the question states lay within 2 m of both
    the lying CAV's reported body row and an object row, so two rows went and one came back)."""
    from gmark_rdf.heads.notability import OtherCav, with_other_cav
    from gmark_rdf.heads.objects import table_from_kg, with_cav_bodies

    raw = _raw()
    raw["agents"][0]["observations"].append(obs("e3", 33.5, 4.0))  # 3.5 m from p's body
    table = with_cav_bodies(table_from_kg(build_kg(parse_scene(raw)), "ego"))
    body = table.body_of.index("p")  # the partner's body row is marked
    near = np.flatnonzero(np.hypot(*(table.xy - (31.75, 4.0)).T) < 2.0).tolist()
    assert len(near) == 2 and body in near  # the body row and e3's row
    out = with_other_cav(table, OtherCav(name="1", xy=np.array([31.75, 4.0]),
                                         plan_xy=np.empty((0, 2))), 2.0)
    assert len(out) == len(table) - 1
    kept = [b for k, b in enumerate(table.body_of) if k not in near]
    assert out.body_of == (*kept, "1")
    assert out.n_objects == len(table) - 2  # the object rows left; the CAV's body follows them
