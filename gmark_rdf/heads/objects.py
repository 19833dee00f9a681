"""The asker's view of a scene as a flat object table, shared by the Q5–Q9 heads.

``ObjectTable`` holds, for one (scene, asker), one row per object the method believes in — an
enriched-KG hypothesis (``table_from_kg``), a late-fused object or a single detection (the
baselines in ``gmark_rdf.bench.baselines``) — with its position, motion cue, box and whether
the asker sees it, plus the CAVs' own states (location, heading, plan). Everything is in
CAV_EGO's frame of the current frame, metres and seconds (x forward, y > 0 right).

Every head reads a table, so the methods compared by ``gmark bench run`` differ only in the
evidence they build (``gmark_rdf.heads.candidates`` runs the Q1–Q4 label rules on it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from gmark_rdf.kg.geometry import (
    compute_shadowing,
)
from gmark_rdf.kg.model import EnrichedKG, Visibility
from gmark_rdf.scene.model import AGENT_BODY_SIZE_M, Agent, FloatArray

ASKER_BODY_M = 2.0  # an object this close to the asker is its own body
_VISIBLE = int(Visibility.VISIBLE)  # a plain int: numpy compares an IntEnum member slowly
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
    role: str = "partner"  # "ego" or "partner", as in the scene
    velocity_mps: FloatArray | None = None  # (2,) as the CAV reports it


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
    #: per row the id of the CAV whose body the row is ("" for an object); () when none is
    body_of: tuple[str, ...] = field(default=())

    @property
    def n_objects(self) -> int:
        """Rows that are objects a method believes in (body rows follow them)."""
        return len(self.xy) - sum(1 for b in self.body_of if b)

    def __post_init__(self) -> None:
        n = len(self.xy)
        shapes = (
            len(self.velocity_mps),
            len(self.size_m),
            len(self.yaw_rad),
            len(self.confidence),
            len(self.visible),
            len(self.history),
            len(self.body_of) if self.body_of else n,
        )
        if any(s != n for s in shapes):
            raise ValueError(f"every ObjectTable column needs {n} rows, got {shapes}")

    def __len__(self) -> int:
        return len(self.xy)


@dataclass(frozen=True, slots=True, kw_only=True)
class MethodView:
    """What a method built for one (scene, asker): the object table, and the KG if it has one."""

    table: ObjectTable
    kg: EnrichedKG | None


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
            role=a.role,
            velocity_mps=None if a.velocity_mps is None else np.asarray(a.velocity_mps, float),
        )
        for a in agents
    )


def with_cav_bodies(table: ObjectTable, radius_m: float = ASKER_BODY_M) -> ObjectTable:
    """The table with the other CAVs' bodies where they are: a partner shares its position, and
    the labels print an object at another CAV as that CAV's location.

    * The row nearest another CAV's position within ``radius_m`` is that CAV's body as someone
      detected it; it is placed at the CAV's position (its other values stay the detection's).
      A detection of a car lies 0.2–0.6 m off it, which misses at the official 0.5 m threshold
      (rule heads, realistic detections, real dev sample: NQ1 F1 0.723 -> 0.741, NQ4 0.776 ->
      0.793). The asker's own body as another CAV detected it keeps the detection's position:
      the labels place it at the annotator's box, whose offset from the pose decides the
      official "behind" test (placed at the pose, oracle detections on the real dev sample
      lost CAV_1's NQ3 F1 1.0 -> 0.39).
    * Each other CAV no row lies within ``radius_m`` of gets a row of its own: a CAV is an
      object at its shared location whether or not anyone's detector reported it (the labels
      count the other CAV's box when the asker annotated it). Body rows follow the object rows:
      confidence 1, visible to the asker, the CAV's shared velocity, a car's footprint, no track.
      Visible, because in the labels a CAV's body is an object only when another CAV annotated
      it — of two CAVs, the asker — so the asker's own detector missing it does not make it
      invisible (marked invisible, the body was a false NQ3 answer for CAV_1 on most real dev
      frames; rule heads, realistic detections: NQ1 F1 0.646 -> 0.723 there, and 0.785 ->
      0.815, NQ3 0.219 -> 0.252 on a simulated val split)."""
    n = len(table)
    xy = table.xy
    # distances on Python floats (sqrt(dx² + dy²), what ``np.linalg.norm`` computes), the
    # table's rows as a list that a placed body updates for the CAVs after it
    rows = xy.tolist()
    moved = False
    missing = []
    for c in sorted(table.others, key=lambda c: c.agent_id):
        cx, cy = c.xy.tolist()
        d = [math.sqrt((x - cx) * (x - cx) + (y - cy) * (y - cy)) for x, y in rows]
        if n and min(d) < radius_m:
            k = d.index(min(d))
            if rows[k] != [cx, cy]:
                rows[k] = [cx, cy]
                moved = True
        else:
            missing.append(c)
    if moved:
        xy = np.array(rows, dtype=np.float64).reshape(n, 2)
    if not missing:
        return table if xy is table.xy else replace(table, xy=xy)
    m = len(missing)
    vel = np.array(
        [c.velocity_mps if c.velocity_mps is not None else (np.nan, np.nan) for c in missing],
        dtype=np.float64,
    ).reshape(m, 2)
    return replace(
        table,
        xy=np.concatenate((xy, [c.xy for c in missing])),
        velocity_mps=np.concatenate((table.velocity_mps, vel)),
        size_m=np.concatenate((table.size_m, [AGENT_BODY_SIZE_M] * m)),
        yaw_rad=np.concatenate((table.yaw_rad, [c.yaw_rad for c in missing])),
        confidence=np.concatenate((table.confidence, [1.0] * m)),
        visible=np.concatenate((table.visible, [True] * m)),
        history=(*table.history, *(np.empty((0, 3)) for _ in missing)),
        labels=(*table.labels, *(f"agent:{c.agent_id}" for c in missing)) if table.labels else (),
        body_of=(*(table.body_of or ("",) * n), *(c.agent_id for c in missing)),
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
        visible=kg.visibility[:, a] == _VISIBLE,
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
