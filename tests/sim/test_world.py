import numpy as np
import pytest

from gmark_rdf.sim.agents import CLASSES, IDM_BY_CLASS, compute_idm_accel, sample_size
from gmark_rdf.sim.world import WorldConfig, simulate_scene


@pytest.mark.parametrize("layout", ["highway", "intersection", "curved"])
def test_layouts_simulate_deterministically(layout):
    a = simulate_scene(cfg=WorldConfig(), seed=3, n_frames=20, layout=layout)
    b = simulate_scene(cfg=WorldConfig(), seed=3, n_frames=20, layout=layout)
    assert a.layout == layout and len(a.frames) == 20
    for fa, fb in zip(a.frames, b.frames, strict=True):
        assert np.array_equal(fa.ids, fb.ids) and np.array_equal(fa.boxes, fb.boxes)
    c = simulate_scene(cfg=WorldConfig(), seed=4, n_frames=20, layout=layout)
    assert not np.array_equal(a.frames[-1].boxes[:5], c.frames[-1].boxes[:5])


def test_cavs_move_and_partner_is_near_at_start():
    s = simulate_scene(cfg=WorldConfig(), seed=11, n_frames=50, n_cavs=3, layout="highway")
    f0, f1 = s.frames[0], s.frames[-1]
    ego0 = f0.boxes[f0.ids == 0][0]
    ego1 = f1.boxes[f1.ids == 0][0]
    assert np.hypot(*(ego1[:2] - ego0[:2])) > 20.0  # 5 s of motion at highway speed
    for cid in (1, 2):
        p = f0.boxes[f0.ids == cid][0]
        assert np.hypot(*(p[:2] - ego0[:2])) < 100.0
    ids = f0.ids
    assert len(set(ids.tolist())) == len(ids)


def test_intersection_has_several_classes_and_parked_cars():
    cfg = WorldConfig(pedestrians_per_100m=1.5, cyclists_per_km=10.0, parked_occupancy=(0.4, 0.4))
    s = simulate_scene(cfg=cfg, seed=2, n_frames=10, layout="intersection")
    f = s.frames[-1]
    names = {CLASSES[c] for c in f.classes}
    assert {"car", "pedestrian", "bicycle"} <= names
    speed = np.hypot(*f.velocities_mps.T)
    assert (speed < 0.01).sum() > 5  # parked / stopped vehicles


def test_velocities_match_motion():
    s = simulate_scene(cfg=WorldConfig(), seed=8, n_frames=3, layout="highway")
    f0, f1 = s.frames[0], s.frames[1]
    for j, i in enumerate(f1.ids[:10]):
        k = np.flatnonzero(f0.ids == i)
        if len(k):
            assert np.allclose(
                (f1.boxes[j, :2] - f0.boxes[k[0], :2]) / 0.1, f1.velocities_mps[j], atol=1e-6
            )


def test_idm_free_road_and_standing_obstacle():
    p = IDM_BY_CLASS["car"]
    kw = dict(
        accel_mps2=np.array([p.accel_mps2]),
        decel_mps2=np.array([p.decel_mps2]),
        headway_s=np.array([p.headway_s]),
        min_gap_m=np.array([p.min_gap_m]),
    )
    free = compute_idm_accel(
        speed_mps=np.array([10.0]),
        desired_mps=np.array([20.0]),
        gap_m=np.array([np.inf]),
        lead_speed_mps=np.array([0.0]),
        **kw,
    )
    assert np.isclose(free[0], p.accel_mps2 * (1 - 0.5**4))
    brake = compute_idm_accel(
        speed_mps=np.array([15.0]),
        desired_mps=np.array([20.0]),
        gap_m=np.array([20.0]),
        lead_speed_mps=np.array([0.0]),
        **kw,
    )
    assert brake[0] < -2.0


def test_car_sizes_are_realistic():
    rng = np.random.default_rng(0)
    lengths = np.array([sample_size("car", rng)[0] for _ in range(4000)])
    assert abs(np.median(lengths) - 4.6) < 0.1
    assert abs(np.percentile(lengths, 5) - 3.9) < 0.1
    assert abs(np.percentile(lengths, 95) - 6.4) < 0.15
    assert sample_size("bus", rng)[0] > 10 and sample_size("pedestrian", rng)[0] < 1


def test_config_validation():
    with pytest.raises(ValueError):
        WorldConfig(layout_weights=(("moon", 1.0),))
    with pytest.raises(ValueError):
        simulate_scene(cfg=WorldConfig(), seed=0, n_frames=0)
