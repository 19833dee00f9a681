"""Detection model: what each CAV's perception reports, given ground truth and its sensor.

A box the CAV's sensor reaches (``SensorConfig`` perception rule) is detected with
probability ``p_max[class] * range_falloff(r) * (occ_floor + (1 - occ_floor) * visible_fraction)``,
with range-dependent Gaussian noise on position, size and yaw, a confidence score, a velocity
estimate and a per-CAV track id that is stable over time. False positives are a Poisson number
per frame, uniform over the sensor disc. Profiles: ``oracle`` (perfect) and ``realistic``.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from gmark_rdf.errors import ConfigError
from gmark_rdf.kg.geometry import wrap_angle
from gmark_rdf.scene.model import CLASSES as SCENE_CLASSES
from gmark_rdf.scene.model import FloatArray

#: Classes a detector reports (the scene contract's, without ``unknown``).
CLASSES: tuple[str, ...] = tuple(c for c in SCENE_CLASSES if c != "unknown")


@dataclass(frozen=True, slots=True, kw_only=True)
class DetectionProfile:
    """All parameters of the detection model (units in the names)."""

    name: str
    p_max: tuple[tuple[str, float], ...]
    range50_m: tuple[tuple[str, float], ...]  # range where the fall-off halves p
    falloff_width_m: float
    occluded_floor: float  # factor at visible_fraction 0 (1 = occlusion does not matter)
    pos_sigma_m: float
    pos_sigma_per_m: float
    size_sigma_frac: float
    yaw_sigma_rad: float
    yaw_sigma_per_m: float
    vel_sigma_mps: float
    tp_conf_mean: float
    tp_conf_std: float
    tp_conf_drop_per_100m: float
    fp_per_frame: float
    fp_conf_mean: float
    fp_conf_std: float
    partner_pose_sigma_m: float
    partner_yaw_sigma_rad: float
    partner_latency_frames: int
    perfect: bool = False

    def __post_init__(self) -> None:
        if {c for c, _ in self.p_max} != set(CLASSES) or {c for c, _ in self.range50_m} != set(
            CLASSES
        ):
            raise ValueError(f"p_max and range50_m must give a value for each class {CLASSES}")
        if any(not 0 <= p <= 1 for _, p in self.p_max) or not 0 <= self.occluded_floor <= 1:
            raise ValueError("probabilities (p_max, occluded_floor) must lie in [0, 1]")
        nonneg = (
            self.falloff_width_m,
            self.pos_sigma_m,
            self.pos_sigma_per_m,
            self.size_sigma_frac,
            self.yaw_sigma_rad,
            self.yaw_sigma_per_m,
            self.vel_sigma_mps,
            self.fp_per_frame,
            self.partner_pose_sigma_m,
            self.partner_yaw_sigma_rad,
            self.partner_latency_frames,
        )
        if any(v < 0 for v in nonneg):
            raise ValueError("noise levels, rates and latency must be >= 0")


ORACLE = DetectionProfile(
    name="oracle",
    p_max=tuple((c, 1.0) for c in CLASSES),
    range50_m=tuple((c, 1e9) for c in CLASSES),
    falloff_width_m=1.0,
    occluded_floor=1.0,
    pos_sigma_m=0.0,
    pos_sigma_per_m=0.0,
    size_sigma_frac=0.0,
    yaw_sigma_rad=0.0,
    yaw_sigma_per_m=0.0,
    vel_sigma_mps=0.0,
    tp_conf_mean=1.0,
    tp_conf_std=0.0,
    tp_conf_drop_per_100m=0.0,
    fp_per_frame=0.0,
    fp_conf_mean=0.0,
    fp_conf_std=0.0,
    partner_pose_sigma_m=0.0,
    partner_yaw_sigma_rad=0.0,
    partner_latency_frames=0,
    perfect=True,
)
"""Perfect perception: every box the sensor reaches, exact values, confidence 1, no clutter."""

REALISTIC = DetectionProfile(
    name="realistic",
    p_max=(
        ("car", 0.85),
        ("truck", 0.85),
        ("bus", 0.85),
        ("motorcycle", 0.79),
        ("bicycle", 0.75),
        ("pedestrian", 0.7),
    ),
    range50_m=(
        ("car", 55.0),
        ("truck", 62.0),
        ("bus", 62.0),
        ("motorcycle", 40.0),
        ("bicycle", 33.0),
        ("pedestrian", 29.0),
    ),
    falloff_width_m=8.0,
    occluded_floor=0.35,
    pos_sigma_m=0.15,
    pos_sigma_per_m=0.004,
    size_sigma_frac=0.05,
    yaw_sigma_rad=0.03,
    yaw_sigma_per_m=0.001,
    vel_sigma_mps=0.5,
    tp_conf_mean=0.88,
    tp_conf_std=0.07,
    tp_conf_drop_per_100m=0.2,
    fp_per_frame=1.5,
    fp_conf_mean=0.35,
    fp_conf_std=0.1,
    partner_pose_sigma_m=0.08,
    partner_yaw_sigma_rad=0.015,
    partner_latency_frames=1,
)
"""V2V4Real's PointPillars, calibrated on its published AP (test split, sync): No Fusion AP@0.5
39.8 / AP@0.7 22.0, Late Fusion 55.0 / 26.7.

Parameters: a car is detected with probability 0.85 near, halved at 55 m (logistic fall-off,
8 m wide); position noise 0.15 m + 4 mm per metre per axis, size 5 %, yaw 0.03 rad + 1 mrad per
metre; confidence N(0.88 - 0.2 r/100 m, 0.07); 1.5 false positives per frame, confidence
N(0.35, 0.1); the partner's pose carries 0.08 m and 0.015 rad of error; partner messages are
one frame (100 ms) old in simulated scenes (real frames are scored synchronously). Other
classes keep the former ratios to the car's values.

Measured by ``gmark sim ap --profile realistic`` (``gmark_rdf.perception.evaluate``, seed 0;
seeds 1 and 2 move each figure by at most 1.1 points), calibrated on the real train split;
AP in percent, ego-only / late fusion, each AP@0.5 / AP@0.7:

* published, test split: 39.8 / 22.0, 55.0 / 26.7
* V2V4Real train GT kit (6,694 frames, 85,333 boxes): 39.7 / 21.7, 56.2 / 25.7
* real test dev sample (408 frames, 6,119 boxes): 32.0 / 16.7, 60.3 / 26.7

The dev sample's CAV_EGO annotated only 50 % of its ground truth (train: 63 %), which caps
ego-only AP there: the gap is the scenes', not the detector's.
"""

PROFILES: dict[str, DetectionProfile] = {"oracle": ORACLE, "realistic": REALISTIC}


def get_profile(name: str) -> DetectionProfile:
    """Profile by name; ConfigError naming the choices otherwise."""
    try:
        return PROFILES[name]
    except KeyError:
        raise ConfigError(
            f"unknown detection profile {name!r}; use one of {sorted(PROFILES)}"
        ) from None


def with_overrides(profile: DetectionProfile, **changes: object) -> DetectionProfile:
    """A copy of ``profile`` with some parameters changed (validated)."""
    return replace(profile, **changes)  # type: ignore[arg-type]


def compute_detection_probability(
    profile: DetectionProfile, classes: list[str], range_m: FloatArray, visible_fraction: FloatArray
) -> FloatArray:
    """Per-box detection probability (boxes the sensor reaches)."""
    if profile.perfect:
        return np.ones(len(classes))
    p_max, r50 = dict(profile.p_max), dict(profile.range50_m)
    pm = np.array([p_max[c] for c in classes])
    half = np.array([r50[c] for c in classes])
    falloff = 1.0 / (1.0 + np.exp((np.asarray(range_m) - half) / profile.falloff_width_m))
    occ = profile.occluded_floor + (1.0 - profile.occluded_floor) * np.asarray(visible_fraction)
    out: FloatArray = np.clip(pm * falloff * occ, 0.0, 1.0)
    return out


def compute_position_sigma(profile: DetectionProfile, range_m: FloatArray) -> FloatArray:
    """Per-axis position noise sigma (metres) at ``range_m``."""
    return profile.pos_sigma_m + profile.pos_sigma_per_m * np.asarray(range_m, dtype=np.float64)


@dataclass(frozen=True, slots=True, kw_only=True)
class Detections:
    """One CAV's report in its own LiDAR frame. ``boxes`` (M, 7); ``gt_index`` -1 for clutter."""

    boxes: FloatArray = field(repr=False)
    classes: tuple[str, ...]
    confidence: FloatArray = field(repr=False)
    velocities_mps: FloatArray = field(repr=False)
    track_ids: tuple[str, ...]
    gt_index: np.ndarray = field(repr=False)


def track_number(seed: int, agent_id: str, gt_id: int) -> int:
    """Stable per-CAV track number of a ground-truth object (hash; same across frames)."""
    digest = hashlib.sha256(f"{seed}:{agent_id}:{gt_id}".encode()).digest()
    return int.from_bytes(digest[:4], "little")


def detect_objects(
    *,
    profile: DetectionProfile,
    agent_id: str,
    boxes: FloatArray,
    classes: list[str],
    ids: np.ndarray,
    velocities_mps: FloatArray,
    reachable: np.ndarray,
    visible_fraction: FloatArray,
    range_m: float,
    rng: np.random.Generator,
    seed: int,
    frame: int,
) -> Detections:
    """Apply ``profile`` to the boxes (already in the CAV's own frame, sensor at the origin).

    ``reachable``: (N,) the sensor perceives the box; ``visible_fraction``: (N,) in [0, 1].
    """
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    r = np.hypot(boxes[:, 0], boxes[:, 1])
    p = compute_detection_probability(profile, classes, r, visible_fraction)
    draw = rng.random(len(boxes))
    idx = np.flatnonzero(np.asarray(reachable, dtype=bool) & (draw < p))
    out = boxes[idx].copy()
    vel = np.asarray(velocities_mps, dtype=np.float64).reshape(-1, 2)[idx].copy()
    m = len(idx)
    sig = compute_position_sigma(profile, r[idx])
    out[:, 0:2] += rng.normal(0.0, 1.0, (m, 2)) * sig[:, None]
    out[:, 3:6] *= np.clip(1.0 + rng.normal(0.0, profile.size_sigma_frac, (m, 3)), 0.5, 1.5)
    out[:, 6] = wrap_angle(
        out[:, 6]
        + rng.normal(0.0, 1.0, m) * (profile.yaw_sigma_rad + profile.yaw_sigma_per_m * r[idx])
    )
    vel += rng.normal(0.0, profile.vel_sigma_mps, (m, 2))
    conf = np.clip(
        rng.normal(
            profile.tp_conf_mean - profile.tp_conf_drop_per_100m * r[idx] / 100.0,
            profile.tp_conf_std,
            m,
        ),
        0.05,
        1.0,
    )
    tracks = [f"{agent_id}-t{track_number(seed, agent_id, int(ids[i]))}" for i in idx]
    cls = [classes[i] for i in idx]
    n_fp = int(rng.poisson(profile.fp_per_frame)) if profile.fp_per_frame > 0 else 0
    if n_fp:
        rad = range_m * np.sqrt(rng.random(n_fp))
        ang = rng.uniform(-np.pi, np.pi, n_fp)
        fp = np.zeros((n_fp, 7))
        fp[:, 0], fp[:, 1] = rad * np.cos(ang), rad * np.sin(ang)
        fp[:, 2] = np.median(boxes[:, 2]) if len(boxes) else -1.0
        fp[:, 3:6] = np.array([4.5, 1.9, 1.6]) * np.clip(
            1 + rng.normal(0, 0.1, (n_fp, 1)), 0.6, 1.4
        )
        fp[:, 6] = rng.uniform(-np.pi, np.pi, n_fp)
        out = np.vstack([out, fp])
        vel = np.vstack([vel, rng.normal(0.0, 1.0, (n_fp, 2))])
        conf = np.concatenate(
            [conf, np.clip(rng.normal(profile.fp_conf_mean, profile.fp_conf_std, n_fp), 0.01, 0.99)]
        )
        tracks += [f"{agent_id}-fp{frame}-{j}" for j in range(n_fp)]
        cls += ["car"] * n_fp
        idx = np.concatenate([idx, -np.ones(n_fp, dtype=np.int64)])
    return Detections(
        boxes=out,
        classes=tuple(cls),
        confidence=conf,
        velocities_mps=vel,
        track_ids=tuple(tracks),
        gt_index=idx.astype(np.int64),
    )


def _round_mm(v: float) -> float:
    x = round(float(v), 3)
    return 0.0 if x == 0 else x


def to_observations(
    agent_id: str,
    boxes: FloatArray,
    classes: tuple[str, ...],
    confidence: FloatArray,
    track_ids: tuple[str, ...],
    *,
    velocities_mps: FloatArray | None = None,
    flags: list[list[str]] | None = None,
) -> list[dict[str, Any]]:
    """Scene-JSON observations (``agent_id/j`` ids, millimetre-rounded numbers) of one CAV's
    detections: ``boxes`` (M, 7) in the frame the scene states, optional (M, 2) velocities (a
    non-finite one, unknown, is left out: the contract's field is optional) and per-detection
    flags."""
    out = []
    for j, b in enumerate(np.asarray(boxes, dtype=np.float64).reshape(-1, 7)):
        obs: dict[str, Any] = {
            "obs_id": f"{agent_id}/{j}",
            "class": classes[j],
            "x_m": _round_mm(b[0]),
            "y_m": _round_mm(b[1]),
            "z_m": _round_mm(b[2]),
            "length_m": _round_mm(b[3]),
            "width_m": _round_mm(b[4]),
            "height_m": _round_mm(b[5]),
            "yaw_rad": _round_mm(b[6]),
            "confidence": _round_mm(confidence[j]),
        }
        if velocities_mps is not None and np.isfinite(velocities_mps[j]).all():
            obs["velocity_mps"] = [_round_mm(v) for v in velocities_mps[j]]
        obs["track_id"] = track_ids[j]
        if flags is not None:
            obs["flags"] = flags[j]
        out.append(obs)
    return out
