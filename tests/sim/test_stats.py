import numpy as np
import pytest

from gmark_rdf.sim.stats import (
    compute_kit_stats,
    compute_mean_stats,
    compute_relative_error,
    format_seeds_table,
    format_stats_table,
)


def _rec(objs, ego, cav1, method="sim_raycast"):
    return {
        "objects": [{"id": i, "x": x, "y": y, "l": ln, "class": c} for i, x, y, ln, c in objs],
        "visible_to": {"ego": ego, "cav1": cav1},
        "visibility_method": method,
    }


def test_hand_computed_stats():
    recs = [
        _rec(
            [(1, 3, 4, 4.0, "car"), (2, 6, 8, 5.0, "car"), (3, 0, 1, 0.6, "pedestrian")],
            [1, 2],
            [2],
        ),
        _rec([(1, 30, 40, 4.0, "car")], [], [], method="unavailable"),
    ]
    st = compute_kit_stats(recs).as_dict()
    assert st["objects_per_frame_mean"] == 2.0 and st["objects_per_frame_max"] == 3.0
    assert st["distance_max_m"] == 50.0
    assert np.isclose(st["distance_median_m"], np.median([5.0, 10.0, 1.0, 50.0]))
    # Shares skip the frame with unknown visibility.
    assert st["share_both"] == pytest.approx(1 / 3) and st["share_only_ego"] == pytest.approx(1 / 3)
    assert st["share_neither"] == pytest.approx(1 / 3) and st["share_only_cav1"] == 0.0
    assert st["car_length_median_m"] == 4.0  # the pedestrian is not a car


def test_table_marks_deviations():
    a = compute_kit_stats([_rec([(1, 3, 4, 4.0, "car")], [1], [1])])
    b = compute_kit_stats([_rec([(1, 6, 8, 4.0, "car")], [1], [1])])
    err = compute_relative_error(b, a)
    assert err["distance_median_m"] == pytest.approx(1.0) and err["car_length_median_m"] == 0.0
    table = format_stats_table([("ref", a), ("other", b)])
    assert "OFF" in table.splitlines()[7] and "ok" in table


def test_mean_over_seeds_and_its_verdicts():
    ref = compute_kit_stats([_rec([(1, 3, 4, 4.0, "car"), (2, 6, 8, 4.0, "car")], [1], [1, 2])])
    near = compute_kit_stats([_rec([(1, 3, 4, 4.0, "car"), (2, 6, 8, 4.4, "car")], [1], [1, 2])])
    far = compute_kit_stats([_rec([(1, 3, 4, 4.0, "car"), (2, 6, 8, 3.2, "car")], [1], [1, 2])])
    mean = compute_mean_stats([near, far]).as_dict()
    assert mean["car_length_median_m"] == pytest.approx((4.2 + 3.6) / 2)
    assert mean["objects_per_frame_mean"] == 2.0
    rows = {
        line.split("|")[1].strip(): line
        for line in format_seeds_table(ref, [("a", near), ("b", far)]).splitlines()
    }
    # median: 4.2 and 3.6 vs 4.0 -> mean 3.9 (2.5 %), worst kit 10 %: ok at 10 % / 20 %
    assert rows["car_length_median_m"].endswith("| 2.5% | 10.0% | ok |")
    strict = format_seeds_table(ref, [("a", near), ("b", far)], each_tolerance=0.05)
    assert "| car_length_median_m | 4.00 | 4.20 | 3.60 | 3.90 | 2.5% | 10.0% | OFF |" in strict
    assert rows["frames"].endswith("| 0 off |")  # a share that is 0 in both is no deviation
    assert rows["share_only_ego"].endswith("| 0.0% | 0.0% | ok |")
