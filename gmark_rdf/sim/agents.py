"""Traffic participants: class table, size sampling and the IDM car-following law."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gmark_rdf.perception.detection import CLASSES as CLASSES  # what a detector reports
from gmark_rdf.sim.geometry import FloatArray

CLASS_INDEX: dict[str, int] = {name: i for i, name in enumerate(CLASSES)}

# Car length quantiles (probability, metres) fitted to the V2V4Real train ground truth
# (p5 3.9, median 4.6, p95 6.4: sedans, SUVs, pickups and vans all labelled "car").
CAR_LENGTH_QUANTILES: tuple[tuple[float, float], ...] = (
    (0.0, 3.5),
    (0.05, 3.9),
    (0.25, 4.35),
    (0.5, 4.6),
    (0.75, 4.95),
    (0.9, 5.7),
    (0.95, 6.4),
    (1.0, 7.2),
)


@dataclass(frozen=True, slots=True, kw_only=True)
class IdmParams:
    """Intelligent Driver Model parameters of one class (Treiber et al. 2000)."""

    accel_mps2: float
    decel_mps2: float
    headway_s: float
    min_gap_m: float


IDM_BY_CLASS: dict[str, IdmParams] = {
    "car": IdmParams(accel_mps2=1.5, decel_mps2=2.0, headway_s=1.4, min_gap_m=2.0),
    "truck": IdmParams(accel_mps2=0.8, decel_mps2=1.5, headway_s=1.8, min_gap_m=3.0),
    "bus": IdmParams(accel_mps2=0.9, decel_mps2=1.5, headway_s=1.8, min_gap_m=3.0),
    "motorcycle": IdmParams(accel_mps2=2.5, decel_mps2=3.0, headway_s=1.0, min_gap_m=1.5),
    "bicycle": IdmParams(accel_mps2=1.0, decel_mps2=1.5, headway_s=1.0, min_gap_m=1.0),
    "pedestrian": IdmParams(accel_mps2=0.8, decel_mps2=1.5, headway_s=0.6, min_gap_m=0.5),
}

# Desired-speed factor per class relative to the layout's car speed (pedestrians/bicycles absolute).
SPEED_FACTOR: dict[str, float] = {"car": 1.0, "truck": 0.85, "bus": 0.8, "motorcycle": 1.05}
VRU_SPEED_MPS: dict[str, tuple[float, float]] = {"bicycle": (3.5, 6.5), "pedestrian": (1.0, 1.7)}


def sample_size(class_name: str, rng: np.random.Generator) -> tuple[float, float, float]:
    """(length, width, height) in metres of one participant of ``class_name``."""
    if class_name == "car":
        probs, lengths = zip(*CAR_LENGTH_QUANTILES, strict=True)
        length = float(np.interp(rng.random(), probs, lengths))
        width = float(np.clip(1.78 + 0.12 * (length - 4.6) + rng.normal(0.0, 0.06), 1.55, 2.3))
        height = float(np.clip(1.5 + 0.12 * (length - 4.6) + rng.normal(0.0, 0.08), 1.3, 2.6))
        return length, width, height
    if class_name == "truck":
        return (
            float(rng.uniform(7.0, 12.5)),
            float(rng.uniform(2.4, 2.6)),
            float(rng.uniform(3.0, 3.9)),
        )
    if class_name == "bus":
        return float(rng.uniform(10.5, 13.0)), 2.55, float(rng.uniform(3.0, 3.4))
    if class_name == "motorcycle":
        return (
            float(rng.uniform(1.9, 2.3)),
            float(rng.uniform(0.7, 0.95)),
            float(rng.uniform(1.3, 1.6)),
        )
    if class_name == "bicycle":
        return (
            float(rng.uniform(1.6, 1.9)),
            float(rng.uniform(0.5, 0.7)),
            float(rng.uniform(1.6, 1.85)),
        )
    if class_name == "pedestrian":
        return (
            float(rng.uniform(0.45, 0.75)),
            float(rng.uniform(0.45, 0.75)),
            float(rng.uniform(1.5, 1.9)),
        )
    raise ValueError(f"unknown class {class_name!r}; use one of {', '.join(CLASSES)}")


def compute_idm_accel(
    *,
    speed_mps: FloatArray,
    desired_mps: FloatArray,
    gap_m: FloatArray,
    lead_speed_mps: FloatArray,
    accel_mps2: FloatArray,
    decel_mps2: FloatArray,
    headway_s: FloatArray,
    min_gap_m: FloatArray,
) -> FloatArray:
    """IDM acceleration; ``gap_m`` = inf where nothing is ahead. Clipped to [-9, accel]."""
    approach = speed_mps - lead_speed_mps
    s_star = min_gap_m + np.maximum(
        0.0, speed_mps * headway_s + speed_mps * approach / (2.0 * np.sqrt(accel_mps2 * decel_mps2))
    )
    free = 1.0 - (speed_mps / np.maximum(desired_mps, 0.1)) ** 4
    inter = (s_star / np.maximum(gap_m, 0.1)) ** 2
    return np.clip(accel_mps2 * (free - inter), -9.0, accel_mps2)
