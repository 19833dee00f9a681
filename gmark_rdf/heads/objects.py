"""The asker's view of a scene as a flat object table, shared by the Q5–Q9 heads.

``ObjectTable`` holds, for one (scene, asker), one row per object the method believes in — an
enriched-KG hypothesis (``table_from_kg``), a late-fused object or a single detection (the
baselines in ``gmark_rdf.bench.baselines``) — with its position, motion cue, box and whether
the asker sees it, plus the CAVs' own states (location, heading, plan). Everything is in
CAV_EGO's frame of the current frame, metres and seconds (x forward, y > 0 right).

``answer_retrieval_from_table`` answers Q1–Q4 on a table with the same geometric rules as the
core KG head (``gmark_rdf.heads.retrieval``): notable = closer than ``radius_m`` to the asker's
planned path (segments from its position), not behind it, not its own body, confidence at least
``min_confidence``; the 3 nearest to the path, ordered by distance to the ego origin; Q1/Q3 the
visible / not-visible partition; Q2 the nearest boxes shadowing a not-visible object in range.
The KG method keeps using the core head; baselines without a KG use this one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from gmark_rdf.heads.retrieval import RetrievalConfig
from gmark_rdf.kg.geometry import (
    compute_box_corners,
    compute_polyline_distance,
    compute_shadowing,
)
from gmark_rdf.kg.model import EnrichedKG, Visibility
from gmark_rdf.qa.text import answer_nq1, answer_nq2, answer_nq3, answer_nq4
from gmark_rdf.scene.model import Agent, FloatArray

ASKER_BODY_M = 2.0  # an object this close to the asker is its own body
TOP_K = 3


@dataclass(frozen=True, slots=True, kw_only=True)
class CavState:
    """A CAV as the asker knows it: location, heading, planned waypoints (K, 2) every dt_s."""

    agent_id: str
    xy: FloatArray  # (2,)
    yaw_rad: float
    plan_xy: FloatArray  # (K, 2), K may be 0
    plan_dt_s: float
    sensor_range_m: float


@dataclass(frozen=True, slots=True, kw_only=True)
class ObjectTable:
    """N objects seen from one asker. ``labels`` name each row (IRI or detection id)."""

    asker: CavState
    others: tuple[CavState, ...]
    xy: FloatArray  # (N, 2)
    velocity_mps: FloatArray  # (N, 2), NaN where unknown
    size_m: FloatArray  # (N, 2) length, width
    yaw_rad: FloatArray  # (N,)
    confidence: FloatArray  # (N,)
    visible: np.ndarray  # (N,) bool: the asker sees the object (or a method's proxy of it)
    history: tuple[FloatArray, ...]  # per row (M, 3) rows (t_s, x_m, y_m), oldest first
    t_s: float  # timestamp of the current frame
    labels: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        n = len(self.xy)
        shapes = (
            len(self.velocity_mps),
            len(self.size_m),
            len(self.yaw_rad),
            len(self.confidence),
            len(self.visible),
            len(self.history),
        )
        if any(s != n for s in shapes):
            raise ValueError(f"every ObjectTable column needs {n} rows, got {shapes}")

    def __len__(self) -> int:
        return len(self.xy)


def cav_states_from_agents(agents: Sequence[Agent]) -> tuple[CavState, ...]:
    """Each CAV's location, heading, plan and sensor range as the scene states them."""
    return tuple(
        CavState(
            agent_id=a.agent_id,
            xy=np.array([a.pose.x_m, a.pose.y_m]),
            yaw_rad=a.pose.yaw_rad,
            plan_xy=np.asarray(a.planned_trajectory, dtype=np.float64).reshape(-1, 2),
            plan_dt_s=a.trajectory_dt_s,
            sensor_range_m=a.sensor_range_m,
        )
        for a in agents
    )


def table_from_kg(kg: EnrichedKG, asker_id: str) -> ObjectTable:
    """One row per hypothesis; ``visible`` = vis(h, asker) is visible."""
    a = kg.agent_index(asker_id)
    cavs = cav_states_from_agents(kg.agents)
    h = kg.hypotheses
    return ObjectTable(
        asker=cavs[a],
        others=tuple(c for i, c in enumerate(cavs) if i != a),
        xy=h.xy,
        velocity_mps=kg.velocity_mps,
        size_m=h.size_m,
        yaw_rad=h.yaw_rad,
        confidence=h.confidence,
        visible=kg.visibility[:, a] == Visibility.VISIBLE,
        history=kg.history_xy,
        t_s=kg.scene.timestamp_s,
        labels=tuple(f"h{k}" for k in range(len(h))),
    )


def compute_shadow_from(
    viewpoint: FloatArray, corners: FloatArray, centres: FloatArray, blockers: np.ndarray
) -> FloatArray:
    """(T, O) centre distance of box o where it shadows box centre t seen from ``viewpoint``,
    ``inf`` elsewhere: the enrichment stage's line-of-sight rule (``kg.geometry``), one
    viewpoint, the boxes as their own targets (a box never shadows itself)."""
    shadow: FloatArray = compute_shadowing(
        viewpoint[None], corners, centres, centres, blockers[None]
    )[0]
    np.fill_diagonal(shadow, np.inf)
    return shadow


def compute_path_distance(table: ObjectTable, points: FloatArray | None = None) -> FloatArray:
    """Distance (N,) of the rows (or ``points``) to the asker's planned path; inf without a plan."""
    pts = table.xy if points is None else points
    if len(table.asker.plan_xy) == 0 or len(pts) == 0:
        return np.full(len(pts), np.inf)
    poly = np.vstack([table.asker.xy, table.asker.plan_xy])
    return compute_polyline_distance(pts, poly)[0]


def compute_notable_rows(table: ObjectTable, cfg: RetrievalConfig | None = None) -> list[int]:
    """Rows of the Q4 list in sentence order (see the module docstring)."""
    cfg = cfg or RetrievalConfig()
    if len(table) == 0:
        return []
    d = compute_path_distance(table)
    rel = table.xy - table.asker.xy
    heading = np.array([np.cos(table.asker.yaw_rad), np.sin(table.asker.yaw_rad)])
    ok = (
        (d < cfg.radius_m)
        & (rel @ heading >= 0)
        & (np.linalg.norm(rel, axis=1) >= ASKER_BODY_M)
        & (table.confidence >= cfg.min_confidence)
    )
    top = sorted(np.flatnonzero(ok).tolist(), key=lambda k: (d[k], k))[:TOP_K]
    return sorted(top, key=lambda k: (float(table.xy[k] @ table.xy[k]), k))


def compute_occluder_rows(table: ObjectTable, cfg: RetrievalConfig | None = None) -> list[int]:
    """Rows shadowing a not-visible object within the asker's range, nearest to the asker first."""
    cfg = cfg or RetrievalConfig()
    keep = table.confidence >= cfg.min_confidence
    dist = np.linalg.norm(table.xy - table.asker.xy, axis=1)
    targets = np.flatnonzero(keep & ~table.visible & (dist <= table.asker.sensor_range_m))
    if len(targets) == 0:
        return []
    corners = compute_box_corners(table.xy, table.size_m[:, 0], table.size_m[:, 1], table.yaw_rad)
    blockers = keep & (dist >= ASKER_BODY_M)
    shadow = compute_shadow_from(table.asker.xy, corners, table.xy, blockers)[targets]
    best = np.argmin(shadow, axis=1)
    hit = np.isfinite(shadow[np.arange(len(targets)), best])
    rows = sorted(set(best[hit].tolist()), key=lambda k: (dist[k], k))
    return rows[:TOP_K]


def answer_retrieval_from_table(
    table: ObjectTable, task: str, cfg: RetrievalConfig | None = None
) -> tuple[list[int], str]:
    """(rows, sentence) of Q1–Q4 (``task`` in q1..q4) by the core head's geometric rules."""
    if task == "q2":
        rows = compute_occluder_rows(table, cfg)
        return rows, answer_nq2([tuple(table.xy[k]) for k in rows])
    rows = compute_notable_rows(table, cfg)
    if task == "q1":
        rows = [k for k in rows if table.visible[k]]
    elif task == "q3":
        rows = [k for k in rows if not table.visible[k]]
    fmt = {"q1": answer_nq1, "q3": answer_nq3, "q4": answer_nq4}[task]
    return rows, fmt([tuple(table.xy[k]) for k in rows])
