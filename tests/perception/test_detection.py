import numpy as np
import pytest

from gmark_rdf.errors import ConfigError
from gmark_rdf.perception.detection import (
    ORACLE,
    REALISTIC,
    compute_detection_probability,
    compute_position_sigma,
    detect_objects,
    get_profile,
    with_overrides,
)

N = 20000


def _run(profile, x_m=30.0, vf=1.0, seed=1, agent="ego", cls="car", frame=0):
    boxes = np.tile([x_m, 0.0, -1.0, 4.5, 1.9, 1.5, 0.0], (N, 1))
    return detect_objects(
        profile=profile,
        agent_id=agent,
        boxes=boxes,
        classes=[cls] * N,
        ids=np.arange(N),
        velocities_mps=np.tile([10.0, 0.0], (N, 1)),
        reachable=np.ones(N, bool),
        visible_fraction=np.full(N, vf),
        range_m=80.0,
        rng=np.random.default_rng(seed),
        seed=7,
        frame=frame,
    )


def test_oracle_is_exact():
    d = _run(ORACLE)
    assert len(d.boxes) == N and (d.gt_index >= 0).all()
    assert np.allclose(d.boxes[:, 0], 30.0) and np.allclose(d.confidence, 1.0)
    assert np.allclose(d.velocities_mps, [10.0, 0.0])


@pytest.mark.parametrize(
    ("x_m", "vf", "cls"), [(20.0, 1.0, "car"), (70.0, 1.0, "car"), (30.0, 0.3, "pedestrian")]
)
def test_detection_rate_matches_profile(x_m, vf, cls):
    prof = with_overrides(REALISTIC, fp_per_frame=0.0)
    d = _run(prof, x_m=x_m, vf=vf, cls=cls)
    p = compute_detection_probability(prof, [cls], np.array([x_m]), np.array([vf]))[0]
    assert abs(len(d.boxes) / N - p) < 4 * np.sqrt(p * (1 - p) / N) + 1e-3
    assert p < 0.999  # the realistic profile does miss objects


def test_detection_probability_falls_with_range_and_occlusion():
    p = compute_detection_probability(
        REALISTIC, ["car"] * 3, np.array([10.0, 60.0, 90.0]), np.ones(3)
    )
    assert p[0] > p[1] > p[2]
    q = compute_detection_probability(
        REALISTIC, ["car"] * 2, np.array([20.0, 20.0]), np.array([1.0, 0.2])
    )
    assert q[0] > q[1]


def test_position_noise_sigma_grows_with_range():
    prof = with_overrides(REALISTIC, fp_per_frame=0.0)
    for x_m in (10.0, 60.0):
        d = _run(prof, x_m=x_m)
        sigma = compute_position_sigma(prof, x_m)
        assert abs(np.std(d.boxes[:, 0] - x_m) / sigma - 1) < 0.05
        assert abs(np.std(d.boxes[:, 1]) / sigma - 1) < 0.05
    assert compute_position_sigma(prof, 60.0) > compute_position_sigma(prof, 10.0)


def test_false_positive_rate_and_confidences():
    prof = with_overrides(REALISTIC, fp_per_frame=0.8)
    boxes = np.zeros((0, 7))
    counts, fp_conf = [], []
    rng = np.random.default_rng(3)
    for f in range(4000):
        d = detect_objects(
            profile=prof,
            agent_id="cav1",
            boxes=boxes,
            classes=[],
            ids=np.zeros(0, int),
            velocities_mps=np.zeros((0, 2)),
            reachable=np.zeros(0, bool),
            visible_fraction=np.zeros(0),
            range_m=80.0,
            rng=rng,
            seed=0,
            frame=f,
        )
        counts.append(len(d.boxes))
        fp_conf.extend(d.confidence)
        assert (d.gt_index == -1).all()
        assert (np.hypot(d.boxes[:, 0], d.boxes[:, 1]) <= 80.0).all()
    assert abs(np.mean(counts) - 0.8) < 0.06
    assert abs(np.mean(fp_conf) - prof.fp_conf_mean) < 0.02
    tp = _run(with_overrides(REALISTIC, fp_per_frame=0.0), x_m=20.0)
    assert np.mean(tp.confidence) > np.mean(fp_conf) + 0.3


def test_track_ids_stable_over_time_and_distinct_across_cavs():
    a0 = _run(ORACLE, agent="ego", seed=1, frame=0)
    a1 = _run(ORACLE, agent="ego", seed=99, frame=5)
    b = _run(ORACLE, agent="cav1", seed=1)
    assert a0.track_ids == a1.track_ids
    assert len(set(a0.track_ids)) == N
    assert not set(a0.track_ids) & set(b.track_ids)


def test_profiles_and_validation():
    assert get_profile("oracle") is ORACLE
    with pytest.raises(ConfigError):
        get_profile("nope")
    with pytest.raises(ValueError):
        with_overrides(REALISTIC, pos_sigma_m=-1.0)
