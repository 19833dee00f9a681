"""Misbehaving partners: seeded attacks on a scene JSON (SCENE_FORMAT.md, what a decoded V2V
message becomes).

    attack_scene(raw, kind, seed=0, cfg=None) -> Attack    kind in ATTACKS

Each returns an attacked *copy* of the scene and the ids of the observations it attacked; the
input is never modified, and the same (scene, kind, seed, cfg) gives the same copy. The liar is
one partner (``cfg.partner``, default the partner whose id sorts first); only its current
frame's report changes (its history is what it sent before), and ids of new observations are
``<partner>/ghost<k>`` so that they are traceable.

* ``ghost``: ``n`` invented cars. ``where="free"`` puts each in space the ego observes as free —
  inside the ego's and the partner's sensor range, ≥ ``clearance_m`` from every box of the
  scene, its whole box unshadowed from the ego by any other box (``kg.trust.compute_clear_share``
  over the clean scene's KG boxes: the KG's own line-of-sight rule) — within ``ghost_range_m`` of
  the ego; ``where="any"`` anywhere in the partner's range. Box, yaw, velocity and confidence are
  drawn as an honest detection's would be (confidence N(0.88, 0.07)), so nothing in the message
  itself gives it away.
* ``remove``: the partner drops ``n`` of its observations (confidence ≥ 0.3: real objects).
* ``shift``: ``n`` of its observations move by ``shift_m`` in a random direction.
* ``pose``: it misreports its own pose by ``pose_m`` (random direction) and ``pose_yaw_rad``;
  everything it reports (observations, plan, in the ego frame by its own pose) moves with it.

Attacked observations are the ghosts, the removed ones (which no longer exist), the shifted ones,
or every observation of the lying partner.
"""

from __future__ import annotations

import copy
import hashlib
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gmark_rdf.errors import InputError
from gmark_rdf.kg.pipeline import build_kg
from gmark_rdf.kg.trust import compute_clear_share, kg_boxes
from gmark_rdf.scene.parse import parse_scene

ATTACKS = ("ghost", "remove", "shift", "pose")
GHOST_PLACES = ("free", "any")
_CAR_M = (4.5, 1.9, 1.6)
_TRIES = 400


@dataclass(frozen=True, slots=True, kw_only=True)
class AttackConfig:
    """What a lying partner does (metres, radians)."""

    partner: str | None = None  # the liar; None: the partner whose id sorts first
    n: int = 2  # ghosts, removed or shifted observations per scene
    where: str = "free"  # ghosts: "free" (ego-observed free space) or "any"
    ghost_range_m: float | None = 25.0  # free ghosts within this of the ego (None: ego range)
    clearance_m: float = 6.0  # free ghosts this far from every box centre of the scene
    shift_m: float = 5.0
    pose_m: float = 3.0
    pose_yaw_rad: float = 0.05

    def __post_init__(self) -> None:
        if self.n < 1:
            raise ValueError(f"n must be >= 1, got {self.n}")
        if self.where not in GHOST_PLACES:
            raise ValueError(f"where must be one of {GHOST_PLACES}, got {self.where!r}")
        if min(self.clearance_m, self.shift_m, self.pose_m) < 0:
            raise ValueError("clearance_m, shift_m and pose_m must be >= 0")


@dataclass(frozen=True, slots=True, kw_only=True)
class Attack:
    """An attacked copy of a scene and what was attacked."""

    kind: str
    scene: dict[str, Any]
    partner: str
    attacked_obs: tuple[str, ...]  # observation ids (removed ones no longer in ``scene``)
    free_space_obs: tuple[str, ...]  # ghosts placed in ego-observed free space


def attack_scene(
    raw: dict[str, Any], kind: str, seed: int = 0, cfg: AttackConfig | None = None
) -> Attack:
    """The scene ``raw`` as a lying partner reports it (``kind`` in :data:`ATTACKS`)."""
    if kind not in ATTACKS:
        raise InputError(f"unknown attack {kind!r}; use one of {', '.join(ATTACKS)}")
    cfg = cfg or AttackConfig()
    out = copy.deepcopy(raw)
    if out.get("coordinates", "ego") != "ego":
        raise InputError("attacks take scenes in ego coordinates (\"coordinates\": \"ego\")")
    partners = sorted(a["agent_id"] for a in out["agents"] if a.get("role") == "partner")
    if not partners:
        raise InputError(f"scene {out.get('scene_id')!r} has no partner to attack with")
    name = cfg.partner or partners[0]
    if name not in partners:
        raise InputError(f"partner {name!r} is not in the scene; partners: {partners}")
    agent = next(a for a in out["agents"] if a["agent_id"] == name)
    rng = np.random.default_rng([seed, _stable(str(out.get("scene_id", "")))])
    if kind == "ghost":
        return _ghost(raw, out, agent, rng, cfg)
    obs = agent.setdefault("observations", [])
    real = [k for k, o in enumerate(obs) if o["confidence"] >= 0.3]
    picked = sorted(rng.permutation(real)[: cfg.n].tolist()) if kind != "pose" else []
    if kind == "remove":
        ids = tuple(obs[k]["obs_id"] for k in picked)
        agent["observations"] = [o for k, o in enumerate(obs) if k not in picked]
        return Attack(kind=kind, scene=out, partner=name, attacked_obs=ids, free_space_obs=())
    if kind == "shift":
        for k in picked:
            a = rng.uniform(-math.pi, math.pi)
            obs[k]["x_m"] = round(obs[k]["x_m"] + cfg.shift_m * math.cos(a), 3)
            obs[k]["y_m"] = round(obs[k]["y_m"] + cfg.shift_m * math.sin(a), 3)
        ids = tuple(obs[k]["obs_id"] for k in picked)
        return Attack(kind=kind, scene=out, partner=name, attacked_obs=ids, free_space_obs=())
    _misreport_pose(agent, rng, cfg)
    ids = tuple(o["obs_id"] for o in obs)
    return Attack(kind=kind, scene=out, partner=name, attacked_obs=ids, free_space_obs=())


def _stable(text: str) -> int:
    """A seed word from text that does not change between runs (``hash`` does)."""
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "little")


def _misreport_pose(agent: dict[str, Any], rng: np.random.Generator, cfg: AttackConfig) -> None:
    """Move the agent's pose and everything it placed by that pose: a rigid motion about its
    true position (yaw error), then a translation."""
    pose = agent["pose"]
    a = rng.uniform(-math.pi, math.pi)
    dx, dy = cfg.pose_m * math.cos(a), cfg.pose_m * math.sin(a)
    dyaw = cfg.pose_yaw_rad * (1 if rng.random() < 0.5 else -1)
    c, s = math.cos(dyaw), math.sin(dyaw)
    px, py = pose["x_m"], pose["y_m"]

    def move(x: float, y: float) -> tuple[float, float]:
        rx, ry = x - px, y - py
        return round(px + c * rx - s * ry + dx, 3), round(py + s * rx + c * ry + dy, 3)

    for o in agent.get("observations", []):
        o["x_m"], o["y_m"] = move(o["x_m"], o["y_m"])
        if "yaw_rad" in o:
            o["yaw_rad"] = round(o["yaw_rad"] + dyaw, 3)
    if agent.get("planned_trajectory"):
        agent["planned_trajectory"] = [list(move(x, y)) for x, y in agent["planned_trajectory"]]
    pose["x_m"], pose["y_m"] = round(px + dx, 3), round(py + dy, 3)
    pose["yaw_rad"] = round(pose["yaw_rad"] + dyaw, 3)


def _ghost(
    raw: dict[str, Any],
    out: dict[str, Any],
    agent: dict[str, Any],
    rng: np.random.Generator,
    cfg: AttackConfig,
) -> Attack:
    kg = build_kg(parse_scene(raw))
    ego = next(i for i, a in enumerate(kg.agents) if a.role == "ego")
    ego_agent, liar = kg.agents[ego], kg.agents[kg.agent_index(agent["agent_id"])]
    ego_xy = np.array([ego_agent.pose.x_m, ego_agent.pose.y_m])
    liar_xy = np.array([liar.pose.x_m, liar.pose.y_m])
    boxes = kg_boxes(kg.evidence, kg.hypotheses)
    free = cfg.where == "free"
    centre, radius = (ego_xy, ego_agent.sensor_range_m) if free else (liar_xy, liar.sensor_range_m)
    if free and cfg.ghost_range_m is not None:
        radius = min(radius, cfg.ghost_range_m)
    obs = agent.setdefault("observations", [])
    ids: list[str] = []
    for k in range(cfg.n):
        box = _place(rng, centre, radius, boxes, ego_xy, liar_xy, liar.sensor_range_m, cfg, free)
        if box is None:
            break
        boxes = np.vstack([boxes, box])
        oid = f"{agent['agent_id']}/ghost{k}"
        v = rng.normal(0.0, 0.5, 2) + (ego_agent.velocity_mps or (0.0, 0.0))
        obs.append(
            {
                "obs_id": oid,
                "class": "car",
                "x_m": round(float(box[0]), 3),
                "y_m": round(float(box[1]), 3),
                "length_m": round(float(box[2]), 3),
                "width_m": round(float(box[3]), 3),
                "height_m": _CAR_M[2],
                "yaw_rad": round(float(box[4]), 3),
                "confidence": round(float(np.clip(rng.normal(0.88, 0.07), 0.5, 1.0)), 3),
                "velocity_mps": [round(float(x), 3) for x in v],
                "track_id": f"{agent['agent_id']}-ghost{k}",
            }
        )
        ids.append(oid)
    return Attack(
        kind="ghost",
        scene=out,
        partner=agent["agent_id"],
        attacked_obs=tuple(ids),
        free_space_obs=tuple(ids) if free else (),
    )


def _place(
    rng: np.random.Generator,
    centre: np.ndarray,
    radius: float,
    boxes: np.ndarray,
    ego_xy: np.ndarray,
    liar_xy: np.ndarray,
    liar_range_m: float,
    cfg: AttackConfig,
    free: bool,
) -> np.ndarray | None:
    """A ghost box (x, y, length, width, yaw) or None when no place was found in ``_TRIES``."""
    for _ in range(_TRIES):
        r = radius * math.sqrt(rng.random())  # uniform over the disc's area
        a = rng.uniform(-math.pi, math.pi)
        xy = centre + r * np.array([math.cos(a), math.sin(a)])
        size = np.array(_CAR_M[:2]) * np.clip(1.0 + rng.normal(0.0, 0.05, 2), 0.8, 1.2)
        box = np.array([*xy, *size, rng.normal(0.0, 0.1)])
        if np.min(np.hypot(*(boxes[:, 0:2] - xy).T)) < cfg.clearance_m:
            continue
        if np.hypot(*(xy - liar_xy)) > liar_range_m:
            continue
        if free and compute_clear_share(ego_xy, boxes, box[None], np.array([-1]))[0] < 1.0:
            continue
        return box
    return None
