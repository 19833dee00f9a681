"""Evaluation constants of V2V-GoT-QA (BENCHMARK.md §5)."""

from __future__ import annotations

DISTANCE_THRESHOLDS_M: tuple[float, ...] = (0.5, 1.0, 2.0, 4.0)
GROUNDING_NODES: tuple[int, ...] = (1, 2, 3, 5, 7)  # greedy one-to-one, strict d < τ
MOTION_NODES: tuple[int, ...] = (5, 7)
ANY_MATCH_NODES: tuple[int, ...] = (4,)  # any-match, non-strict d ≤ τ
MAX_ANSWER_OBJECTS = 3
NUM_TRAJECTORY_WAYPOINTS = 6
L2_HORIZONS: tuple[tuple[str, int], ...] = (("1s", 2), ("2s", 4), ("3s", 6))
EGO_BOX_LENGTH_M = 4.0
EGO_BOX_WIDTH_M = 2.0
ACTION_L1_NORMALIZER = 8.0
ALL_NODES: tuple[int, ...] = tuple(range(1, 10))


def tau_label(tau: float) -> str:
    """0.5 -> '0.5', 1.0 -> '1' (keys such as ``f1@0.5``, ``precision@1``)."""
    return f"{tau:g}"
