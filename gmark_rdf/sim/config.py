"""One configuration for a simulator run: world, sensor, kit geometry (all frozen, all seeded)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from gmark_rdf.sim.sensor import SensorConfig
from gmark_rdf.sim.world import WorldConfig

KIT_VERSION = "sim-1.0.0"


@dataclass(frozen=True, slots=True, kw_only=True)
class KitConfig:
    """Kit geometry. ``gt_range_m`` = (x_min, x_max, y_min, y_max) in the CAV_EGO LiDAR frame,
    the OpenCOOD/V2V4Real ground-truth range; ``lidar_height_m`` above the ground."""

    gt_range_m: tuple[float, float, float, float] = (-100.0, 100.0, -40.0, 40.0)
    lidar_height_m: float = 1.8
    decimals: int = 4

    def __post_init__(self) -> None:
        x0, x1, y0, y1 = self.gt_range_m
        if not (x0 < 0 < x1 and y0 < 0 < y1):
            raise ValueError("gt_range_m must be (x_min<0<x_max, y_min<0<y_max) metres")
        if self.lidar_height_m < 0 or not 0 <= self.decimals <= 8:
            raise ValueError("lidar_height_m must be >= 0 and decimals in 0..8")


@dataclass(frozen=True, slots=True, kw_only=True)
class SimConfig:
    """Everything a kit depends on besides the seed; stored in the kit manifest."""

    world: WorldConfig = field(default_factory=WorldConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    kit: KitConfig = field(default_factory=KitConfig)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)
