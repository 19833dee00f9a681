"""Methods compared by ``gmark bench run``: what each one is allowed to know, on the same inputs.

Every method starts from the same scene JSON (``bench make``) and the same question text, and
answers all nine nodes with the same heads (``gmark_rdf.heads``); they differ only in the object
evidence they build. Common input preparation (``prepare_scene``), applied to all of them:

* **latency compensation** is the core's (``gmark_rdf.scene.latency``, applied by
  ``parse_scene``): a partner's message stamped older than the scene (the simulator's 100 ms
  latency) is brought forward by constant velocity;
* **the question is authoritative** for the asker: its location (``I am CAV_1 at L``) replaces
  the reported pose position and the plan it states (TE6), when it states one, replaces the
  asker's planned trajectory (they agree up to rounding for CAV_EGO, and up to the latency
  re-sampling for CAV_1).

Methods:

* ``gmark`` — the provenance-aware KG of the core (``build_kg``: class-gated association,
  per-agent visibility, track-history motion cues); Q1–Q4 by the core KG head
  (``heads.retrieval.answer_from_kg``), Q5–Q9 by the deterministic heads over its hypotheses.
* ``ego-only`` — no cooperation: every observation not made by the asker (current frame and
  history) is dropped before the KG is built; the other CAV's pose and plan stay known (V2V
  intent sharing, and the NQ6 question states them anyway). What the asker alone could know.
* ``late-fusion`` — a flat fused object list: the agents' detections are merged by the same
  class gate and greedy one-to-one rule (``kg.associate``: confidence-weighted position — a list
  of boxes and scores does not say who saw a box from how far, which the KG's precision weights
  use —, noisy-or confidence, weighted reported velocity), then provenance, per-agent visibility
  and track history are thrown away. Q1/Q3 then need a visibility proxy: an object counts as
  visible to the asker iff it is inside the asker's sensor range and no nearer fused box
  shadows it from the asker's position (line of sight over the fused list). Same geometric
  rules for Q1–Q4 (``heads.objects.answer_retrieval_from_table``) and the same Q5–Q9 heads.
* ``flat`` — unstructured object-level features: every detection is its own object, no
  association; each keeps the features it carries (its source CAV, confidence, box, reported
  velocity, and its own tracker's history). Visible iff the asker made the detection. An object
  seen by both CAVs appears twice (once visible, once not) — the cost of having no association.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from gmark_rdf.heads.learned.features import TABLE_COLUMNS as TABLE_PSI
from gmark_rdf.heads.objects import (
    ASKER_BODY_M,
    MethodView,
    ObjectTable,
    cav_states_from_agents,
    compute_shadow_from,
    table_from_kg,
    with_cav_bodies,
)
from gmark_rdf.kg import build_kg
from gmark_rdf.kg.associate import associate
from gmark_rdf.kg.config import AssociationConfig
from gmark_rdf.kg.evidence import build_local_evidence, collect_track_history
from gmark_rdf.kg.features import COLUMNS as PSI
from gmark_rdf.kg.features import DIS, PROV, UNC, VIS
from gmark_rdf.kg.geometry import compute_box_corners
from gmark_rdf.kg.pipeline import track_hypotheses_once
from gmark_rdf.scene import parse_scene
from gmark_rdf.scene.edit import with_agent_state, without_observations
from gmark_rdf.scene.model import FloatArray, Frame, Scene

RawScene = dict[str, Any]  # scene JSON at the boundary (SCENE_FORMAT.md)
_LATE_FUSION_ASSOCIATION = AssociationConfig(position_weights="confidence")
METHODS: tuple[str, ...] = ("gmark", "ego-only", "late-fusion", "flat")


# --- input preparation ----------------------------------------------------------------------


def prepare_scene(raw: RawScene, *, asker_id: str, drop_others: bool = False) -> RawScene:
    """``raw`` for one question: with ``drop_others``, a copy with only the asker's observations."""
    if not drop_others:
        return raw
    out = copy.deepcopy(raw)
    for frame in [out, *out.get("history", [])]:
        for agent in frame["agents"]:
            if agent["agent_id"] != asker_id:
                agent["observations"] = []
    return out


def with_question_asker(
    scene: Scene,
    asker_id: str,
    asker_xy: tuple[float, float] | None = None,
    asker_plan: FloatArray | None = None,
) -> Scene:
    """The parsed (latency-compensated) scene with the question's asker location and plan."""
    plan = None if asker_plan is None else np.asarray(asker_plan, np.float64).tolist()
    dt = None if asker_plan is None else 0.5
    return with_agent_state(scene, asker_id, xy=asker_xy, plan=plan, plan_dt_s=dt)


# --- methods --------------------------------------------------------------------------------


def _asker_only(scene: Scene, asker_id: str) -> Scene:
    """``scene`` with only ``asker_id``'s observations, in every frame: the ``ego-only`` scene
    from a parsed one (as ``parse_scene(prepare_scene(raw, drop_others=True))``: each agent's
    message is parsed and latency-compensated on its own)."""

    def frame(f: Frame) -> Frame:
        agents = tuple(
            a if a.agent_id == asker_id else replace(a, observations=()) for a in f.agents
        )
        return replace(f, agents=agents)

    return replace(scene, current=frame(scene.current), history=tuple(map(frame, scene.history)))


# Each builder gets the question's scene (``base`` with the asker's stated location and plan) and
# ``base``, whose asker-independent KG work (``track_hypotheses_once``) every view shares.


def _gmark(scene: Scene, asker_id: str, base: Scene) -> MethodView:
    kg = build_kg(scene, tracked=track_hypotheses_once(base))
    return MethodView(table=table_from_kg(kg, asker_id), kg=kg)


def _gmark_without_candidates(scene: Scene, asker_id: str, base: Scene) -> MethodView:
    """The KG without its candidates: the detections no other CAV confirmed are dropped."""
    kg = build_kg(scene, tracked=track_hypotheses_once(base))
    alone = {
        kg.evidence.observations[m].obs_id
        for members, cand in zip(kg.hypotheses.support, kg.hypotheses.is_candidate, strict=True)
        if cand
        for m in members
    }
    kept = without_observations(scene, alone)
    kg = build_kg(kept)
    return MethodView(table=table_from_kg(kg, asker_id), kg=kg)


def _line_of_sight(
    asker_xy: FloatArray, range_m: float, xy: FloatArray, size: FloatArray, yaw: FloatArray
) -> np.ndarray:
    """(N,) in range and not shadowed by a nearer box (the late-fusion visibility proxy)."""
    n = len(xy)
    if n == 0:
        return np.zeros(0, dtype=bool)
    dist = np.linalg.norm(xy - asker_xy, axis=1)
    corners = compute_box_corners(xy, size[:, 0], size[:, 1], yaw)
    shadow = compute_shadow_from(asker_xy, corners, xy, dist >= ASKER_BODY_M)
    seen: np.ndarray = (dist <= range_m) & ~np.isfinite(shadow).any(axis=1)
    return seen


def _kg_free_table(scene: Scene, asker_id: str, *, fuse: bool) -> ObjectTable:
    ev = build_local_evidence(scene)
    cavs = cav_states_from_agents(scene.agents)
    a = next(i for i, s in enumerate(cavs) if s.agent_id == asker_id)
    asker = cavs[a]
    others = tuple(s for i, s in enumerate(cavs) if i != a)
    if fuse:
        h = associate(ev, _LATE_FUSION_ASSOCIATION)
        xy, size, yaw, conf = h.xy, h.size_m, h.yaw_rad, h.confidence
        vel = np.full((len(h), 2), np.nan)
        for k, members in enumerate(h.support):
            rep = [m for m in members if np.isfinite(ev.velocity_mps[m, 0])]
            if rep:
                w = np.maximum(ev.confidence[rep], 1e-6)
                vel[k] = (w / w.sum()) @ ev.velocity_mps[rep]
        visible = _line_of_sight(asker.xy, asker.sensor_range_m, xy, size, yaw)
        history: tuple[FloatArray, ...] = tuple(np.empty((0, 3)) for _ in range(len(h)))
    else:
        xy, size, yaw, conf, vel = ev.xy, ev.size_m, ev.yaw_rad, ev.confidence, ev.velocity_mps
        visible = np.array([o.agent_id == asker_id for o in ev.observations], dtype=bool)
        history = _own_tracks(scene)
    return ObjectTable(
        asker=asker,
        others=others,
        xy=xy,
        velocity_mps=vel,
        size_m=size,
        yaw_rad=yaw,
        confidence=conf,
        visible=visible.reshape(-1),
        history=history,
        t_s=scene.timestamp_s,
    )


def _own_tracks(scene: Scene) -> tuple[FloatArray, ...]:
    """Per current detection, its own tracker's earlier positions (no cross-agent association)."""
    tracks = collect_track_history(scene)
    return tuple(
        np.array(tracks[(o.agent_id, o.track_id)]).reshape(-1, 3)
        if o.track_id is not None and (o.agent_id, o.track_id) in tracks
        else np.empty((0, 3))
        for o in scene.observations
    )


BUILDERS: dict[str, Callable[[Scene, str, Scene], MethodView]] = {
    "gmark": _gmark,
    "gmark-no-candidates": _gmark_without_candidates,
    "ego-only": _gmark,
    "late-fusion": lambda s, a, _: MethodView(table=_kg_free_table(s, a, fuse=True), kg=None),
    "flat": lambda s, a, _: MethodView(table=_kg_free_table(s, a, fuse=False), kg=None),
}


def build_method_view(
    raw: RawScene,
    method: str,
    *,
    asker_id: str,
    asker_xy: tuple[float, float] | None = None,
    asker_plan: FloatArray | None = None,
    parsed: Scene | None = None,
) -> MethodView:
    """The method's evidence for one question (``method`` in :data:`METHODS`); ``parsed`` is
    ``parse_scene(raw)`` when the caller has it: every view built from one parsed scene (both
    askers', every question's) shares the work that no asker's location or plan changes (the
    association and temporal links, ``kg.pipeline.track_hypotheses_once``; for ``ego-only``, the
    asker's own scene too)."""
    if method not in BUILDERS:
        raise ValueError(f"method must be one of {tuple(BUILDERS)}, got {method!r}")
    if parsed is None:
        prepared = prepare_scene(raw, asker_id=asker_id, drop_others=method == "ego-only")
        base = parse_scene(prepared)
    elif method == "ego-only":
        base = parsed.derived(("bench.ego-only", asker_id), lambda s: _asker_only(s, asker_id))
    else:
        base = parsed
    scene = with_question_asker(base, asker_id, asker_xy, asker_plan)
    view = BUILDERS[method](scene, asker_id, base)
    return MethodView(table=with_cav_bodies(view.table), kg=view.kg)


# --- ablations of the KG method, its heads fixed ---------------------------------------------


@dataclass(frozen=True, slots=True, kw_only=True)
class Ablation:
    """What the KG method loses: the evidence a view is built from (``view``, a key of
    ``BUILDERS``), and the features its learned heads get as training medians (``masked``)."""

    name: str
    view: str
    masked: frozenset[str]
    doc: str


#: ψ columns only a KG has (an object table's are filled with 0 by ``compute_psi``)
KG_ONLY: frozenset[str] = frozenset(PSI) - frozenset(TABLE_PSI)
ABLATIONS: dict[str, Ablation] = {
    a.name: a
    for a in (
        Ablation(
            name="no-partner-evidence",
            view="ego-only",
            masked=frozenset(),
            doc="the partners' detections dropped (the asker's own only)",
        ),
        Ablation(
            name="no-provenance",
            view="gmark",
            masked=frozenset(PROV + VIS),
            doc="who detected each hypothesis unknown: support, agents, per-agent visibility",
        ),
        Ablation(
            name="no-candidates",
            view="gmark-no-candidates",
            masked=frozenset(),
            doc="single-detection hypotheses dropped",
        ),
        Ablation(
            name="no-uncertainty",
            view="gmark",
            masked=frozenset(UNC + DIS),
            doc="uncertainty and disagreement unknown",
        ),
        Ablation(
            name="flat-object-list",
            view="flat",
            masked=KG_ONLY,
            doc="every detection its own row, no association (KG-only features unknown)",
        ),
    )
}
