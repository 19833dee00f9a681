import numpy as np
import pytest

from gmark_rdf.sim.geometry import pose_matrix
from gmark_rdf.sim.sensor import SensorConfig, compute_ray_hits, compute_sensor_reading

CAR = (4.5, 1.9, 1.5)


def car(x, y, yaw=0.0, size=CAR):
    length, width, height = size
    return [x, y, height / 2, length, width, height, yaw]


def test_box_behind_box_is_hidden_and_beside_is_not():
    boxes = np.array([car(10, 0), car(25, 0), car(25, 6)])
    hits, free = compute_ray_hits(np.zeros(2), boxes, n_rays=2048, max_range_m=100)
    assert hits[0] > 0 and free[1] > 0
    assert hits[1] == 0  # fully behind the first car
    assert hits[2] == free[2] > 0  # beside it: nothing in the way


def test_partial_occlusion_fraction():
    boxes = np.array([car(10, 0), car(25, 3.0)])
    reading = compute_sensor_reading(
        pose_matrix(0, 0, 0), boxes, range_m=100, n_rays=4096, height_aware=False
    )
    assert 0.0 < reading.visible_fraction[1] < 1.0
    assert reading.visible_fraction[0] == 1.0


def test_range_limit():
    boxes = np.array([car(40, 0), car(0, 80)])
    hits, _ = compute_ray_hits(np.zeros(2), boxes, n_rays=2048, max_range_m=60)
    assert hits[0] > 0 and hits[1] == 0


def test_wrap_around_behind_the_sensor():
    boxes = np.array([car(-20, 0, np.pi)])
    hits, free = compute_ray_hits(np.zeros(2), boxes, n_rays=2048, max_range_m=60)
    expected = 2 * np.degrees(np.arctan2(0.95, 20 - 2.25)) / (360 / 2048)
    assert hits[0] == free[0]
    assert abs(hits[0] - expected) <= 2


def test_own_box_is_transparent():
    boxes = np.array([car(0, 0), car(10, 0)])
    r = compute_sensor_reading(pose_matrix(0, 0, 0, 1.8), boxes, range_m=50, n_rays=1024, own_box=0)
    assert r.hits[0] == 0 and r.hits[1] > 0


def test_height_aware_truck_visible_over_low_car_but_car_hidden_behind_truck():
    pose = pose_matrix(0, 0, 0, 1.8)
    truck = (10.0, 2.5, 3.5)
    low_then_truck = np.array([car(10, 0), car(30, 0, size=truck)])
    r = compute_sensor_reading(
        pose, low_then_truck, range_m=100, n_rays=2048, min_visible_height_m=0.4
    )
    assert r.hits[1] > 0
    truck_then_car = np.array([car(12, 0, size=truck), car(30, 0)])
    r = compute_sensor_reading(
        pose, truck_then_car, range_m=100, n_rays=2048, min_visible_height_m=0.4
    )
    assert r.hits[1] == 0
    # A car right behind a car shows less than 0.4 m of roof: hidden.
    close = np.array([car(8, 0), car(14, 0)])
    r = compute_sensor_reading(pose, close, range_m=100, n_rays=2048, min_visible_height_m=0.4)
    assert r.hits[1] == 0


def test_sensor_config_validation():
    with pytest.raises(ValueError):
        SensorConfig(range_m=())
    assert SensorConfig(range_m=(40.0, 80.0)).range_for(5) == 80.0
