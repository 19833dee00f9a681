"""Configuration of the KG stages: small frozen dataclasses with unit-suffixed defaults.

The class gate table (ε per class, metres) is the one place association thresholds live:

============  =======  ==================================================================
class         ε (m)    why
============  =======  ==================================================================
car           2.0      half a car length: two cars never stand closer, centre to centre
truck         3.0      longer body, larger centre error along it
bus           3.5      longest body
motorcycle    1.5
bicycle       1.2
pedestrian    1.0      people stand closer than a metre only in groups: stay conservative
unknown       1.5
============  =======  ==================================================================
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Literal

from gmark_rdf.scene.model import CLASSES

DEFAULT_GATE_M: Mapping[str, float] = MappingProxyType(
    {
        "car": 2.0,
        "truck": 3.0,
        "bus": 3.5,
        "motorcycle": 1.5,
        "bicycle": 1.2,
        "pedestrian": 1.0,
        "unknown": 1.5,
    }
)


@dataclass(frozen=True, slots=True, kw_only=True)
class AssociationConfig:
    """Conservative association: exact class match and distance below the class gate; how a
    hypothesis' position weighs its observations.

    ``position_weights="precision"`` (default) weighs each observation by its confidence over
    its expected position variance, which the provenance gives: the detector's per-axis noise
    grows with the range from the observing CAV (``detector_sigma_m`` + ``detector_sigma_per_m``
    · r), and a partner's box also carries the error of the partner's pose as the ego knows it
    (``partner_pose_sigma_m``, and ``partner_yaw_sigma_rad`` · r across the line of sight). The
    defaults are the detection model of ``perception.detection.PROFILES["realistic"]`` (a test
    holds them equal). ``"confidence"`` weighs by confidence alone (what a fused box list
    without provenance can do: the ``late-fusion`` baseline).
    """

    gate_m: Mapping[str, float] = field(default_factory=lambda: DEFAULT_GATE_M)
    position_weights: Literal["precision", "confidence"] = "precision"
    detector_sigma_m: float = 0.15
    detector_sigma_per_m: float = 0.004
    partner_pose_sigma_m: float = 0.08
    partner_yaw_sigma_rad: float = 0.015

    def __post_init__(self) -> None:
        missing = [c for c in CLASSES if c not in self.gate_m]
        if missing:
            raise ValueError(f"gate_m needs a gate for every class; missing: {missing}")
        bad = {c: g for c, g in self.gate_m.items() if not g > 0}
        if bad:
            raise ValueError(f"gates must be > 0 metres; got {bad}")
        if self.position_weights not in ("precision", "confidence"):
            raise ValueError(
                "position_weights must be 'precision' or 'confidence'; "
                f"got {self.position_weights!r}"
            )
        out = {
            name: value
            for name, value in (
                ("detector_sigma_m", self.detector_sigma_m),
                ("detector_sigma_per_m", self.detector_sigma_per_m),
                ("partner_pose_sigma_m", self.partner_pose_sigma_m),
                ("partner_yaw_sigma_rad", self.partner_yaw_sigma_rad),
            )
            if not _in_noise_range(name, value)
        }
        if out:
            raise ValueError(
                f"position noise terms out of range: {out}; accepted: {_NOISE_RANGES_TEXT}"
            )


#: accepted (low, high) of each position noise term: a variance of a finite, positive, weighable
#: size for every range a scene may hold (SCENE_FORMAT: boxes within 1 km of the ego)
_NOISE_RANGES: Mapping[str, tuple[float, float]] = MappingProxyType(
    {
        "detector_sigma_m": (1e-3, 100.0),
        "detector_sigma_per_m": (0.0, 1.0),
        "partner_pose_sigma_m": (0.0, 100.0),
        "partner_yaw_sigma_rad": (0.0, 3.2),
    }
)
_NOISE_RANGES_TEXT = ", ".join(f"{k} in [{lo:g}, {hi:g}]" for k, (lo, hi) in _NOISE_RANGES.items())


def _in_noise_range(name: str, value: object) -> bool:
    lo, hi = _NOISE_RANGES[name]
    return (
        isinstance(value, int | float)
        and not isinstance(value, bool)
        and lo <= value <= hi  # NaN fails both
    )


#: p_max and r50 (m) per class of ``perception.detection.REALISTIC``; ``unknown`` as a pedestrian
_P_MAX = {"car": 0.85, "truck": 0.85, "bus": 0.85, "motorcycle": 0.79, "bicycle": 0.75,
          "pedestrian": 0.7, "unknown": 0.7}
_RANGE50_M = {"car": 55.0, "truck": 62.0, "bus": 62.0, "motorcycle": 40.0, "bicycle": 33.0,
              "pedestrian": 29.0, "unknown": 29.0}


@dataclass(frozen=True, slots=True, kw_only=True)
class TrustConfig:
    """The ego's detection model and the trust rule's two numbers."""

    p_max: dict[str, float] = field(default_factory=lambda: dict(_P_MAX))
    range50_m: dict[str, float] = field(default_factory=lambda: dict(_RANGE50_M))
    falloff_width_m: float = 8.0
    occluded_floor: float = 0.35
    prior_honest: float = 0.85  # π: share of partner claims that are real
    flag_below: float = 0.5  # conflictsWithEgoFreeSpace when trust < this
    history_frames: int = 5  # ego detections in this many latest frames count as "seen"

    def __post_init__(self) -> None:
        missing = [c for c in CLASSES if c not in self.p_max or c not in self.range50_m]
        if missing:
            raise ValueError(f"p_max and range50_m need every class; missing: {missing}")
        if not 0.0 < self.prior_honest < 1.0:
            raise ValueError(f"prior_honest must lie in (0, 1), got {self.prior_honest}")
        if not 0.0 <= self.flag_below <= 1.0:
            raise ValueError(f"flag_below must lie in [0, 1], got {self.flag_below}")
        if self.falloff_width_m <= 0 or self.history_frames < 0:
            raise ValueError("falloff_width_m must be > 0 and history_frames >= 0")


@dataclass(frozen=True, slots=True, kw_only=True)
class EnrichmentConfig:
    """Thresholds of enrichment; every distance in metres."""

    near_m: float = 15.0  # `near` relation: centre within this of the agent
    near_trajectory_m: float = 10.0  # `near-trajectory`: within this of the planned path
    path_relevant_m: float = 2.5  # `path-relevant`: inside the corridor of the planned path
    relevance_radius_m: float = 10.0  # r_h = max(0, 1 - d_path / radius)
    low_conflict_max: float = 0.2  # `low-conflict`: disagreement below this
    candidate_uncertainty: float = 0.25  # extra uncertainty of single-observation candidates
    front_half_angle_deg: float = 45.0  # front-of / behind sectors; the rest is left/right
    trust: TrustConfig = field(default_factory=TrustConfig)  # kg.trust

    def __post_init__(self) -> None:
        for name in ("near_m", "near_trajectory_m", "path_relevant_m", "relevance_radius_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0 metres")
        if not 0.0 <= self.low_conflict_max <= 1.0:
            raise ValueError("low_conflict_max must be in [0, 1]")
        if not 0.0 <= self.candidate_uncertainty <= 1.0:
            raise ValueError("candidate_uncertainty must be in [0, 1]")
        if not 0.0 < self.front_half_angle_deg < 90.0:
            raise ValueError("front_half_angle_deg must be in (0, 90)")


#: s_max per class (m/s): how far an object may move between frames with no velocity known
DEFAULT_MAX_SPEED_MPS: dict[str, float] = {
    "car": 40.0,
    "truck": 35.0,
    "bus": 30.0,
    "motorcycle": 40.0,
    "bicycle": 12.0,
    "pedestrian": 4.0,
    "unknown": 20.0,
}


@dataclass(frozen=True, slots=True, kw_only=True)
class TemporalConfig:
    max_speed_mps: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_MAX_SPEED_MPS))
    fit_points: int = 5  # chain positions (besides the current one) the velocity is fitted on
    #: a chain bridges frames that missed its object: a predecessor may be up to this many
    #: seconds older than the previous frame (0: the previous frame only)
    max_gap_s: float = 0.5
    min_heading_speed_mps: float = 0.5  # below this the heading is the box yaw
    min_turn_displacement_m: float = 1.0

    def __post_init__(self) -> None:
        missing = [c for c in CLASSES if c not in self.max_speed_mps]
        if missing:
            raise ValueError(f"max_speed_mps needs every class; missing: {missing}")
        if self.fit_points < 1:
            raise ValueError("fit_points must be >= 1")
        if self.min_heading_speed_mps < 0 or self.min_turn_displacement_m < 0:
            raise ValueError("min_heading_speed_mps and min_turn_displacement_m must be >= 0")
        if isinstance(self.max_gap_s, bool) or not isinstance(self.max_gap_s, int | float) or not (
            0 <= self.max_gap_s < float("inf")
        ):
            raise ValueError(f"max_gap_s must be a finite number >= 0, got {self.max_gap_s!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class KGConfig:
    """One pipeline configuration composing the stage configurations."""

    association: AssociationConfig = field(default_factory=AssociationConfig)
    enrichment: EnrichmentConfig = field(default_factory=EnrichmentConfig)
    temporal: TemporalConfig = field(default_factory=TemporalConfig)
