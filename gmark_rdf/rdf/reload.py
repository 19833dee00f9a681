"""A stored scene graph back into the enriched KG it was written from.

    load_kg(store, scene_id, cfg=None) -> EnrichedKG
    stored_form(kg) -> EnrichedKG        the KG reduced to what its graph records

The graph (``rdf.materialize``) holds the current frame's evidence with every value, and the
order it was listed in (``gmark:index`` on each CAV and each detection); association and
enrichment are deterministic given that evidence in that order, so ``load_kg`` rebuilds the
current frame as a :class:`~gmark_rdf.scene.model.Scene`, runs the KG stages on it again
(``kg.evidence``, ``kg.associate``, ``kg.enrich``) and takes the temporal links from the stored
chains (``gmark:hasPredecessor`` to ``gmark:TrackState`` nodes) instead of from history frames.
Only the evidence is read; every derived value is computed again, and the hypotheses found must
be the stored ones (the same ids derived from the same detections) — a graph that SPARQL
updates changed, or that other association gates built, is a :class:`StoredGraphError`.

What the graph does not record, so a reloaded KG equals ``stored_form`` of the original (every
field, arrays exactly, hypotheses in the same order) rather than the original itself:

* the history frames: ``scene.history`` is empty and ``temporal.frames`` holds only the track
  states on some current hypothesis's chain — one frame per timestamp of such a state, newest
  frame last, each frame's states in the order of the current hypotheses whose chains they are
  on (the history's other hypotheses, and frames no chain passes through, are gone);
* a detection's flags are a set: sorted, without repeats;
* trust (``kg.trust``) is read from the graph, not computed again: an ego detection in a
  history frame restores it, and the history frames are not in the graph;
* an agent without a planned trajectory has no plan node, hence no time step: the default
  (``DEFAULT_TRAJECTORY_DT_S``) — nothing reads the step of an empty plan.

The enrichment and temporal settings are not in the graph: ``cfg`` (default ``KGConfig()``,
what ``gmark build`` and the service use) must be the ones it was built with; the association
gates and position weighting are read from the graph's association plan. Reading is one
``scene_quads`` call, so it works on every store, a remote SPARQL store included.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Sequence
from types import MappingProxyType
from typing import Final

import numpy as np
import pyoxigraph as ox

from gmark_rdf.errors import NotFoundError, stored_graph_error
from gmark_rdf.kg.associate import associate
from gmark_rdf.kg.config import AssociationConfig, KGConfig
from gmark_rdf.kg.enrich import enrich
from gmark_rdf.kg.evidence import build_local_evidence
from gmark_rdf.kg.model import EnrichedKG, FrameHypotheses, IntArray, TemporalLinks
from gmark_rdf.kg.temporal import compute_chain_motion
from gmark_rdf.rdf import iri
from gmark_rdf.rdf.store import SceneStore
from gmark_rdf.rdf.vocab import CLASS_TERMS, NS, PROV_NS, RDF_TYPE
from gmark_rdf.scene.model import (
    DEFAULT_TRAJECTORY_DT_S,
    Agent,
    Frame,
    Observation,
    Pose2D,
    Role,
    Scene,
    observer_range,
)

_CLASS_OF: Final = {NS + term: cls for cls, term in CLASS_TERMS.items()}
_EMPTY_TRACK: Final = np.empty((0, 3))
#: (t_s, x_m, y_m) of one chain member; a chain is its members, newest first
ChainRow = tuple[float, float, float]


def load_kg(store: SceneStore, scene_id: str, cfg: KGConfig | None = None) -> EnrichedKG:
    """The KG of the stored scene ``scene_id`` (see the module docstring)."""
    quads = store.scene_quads(scene_id)
    if not quads:
        raise NotFoundError(f"no scene {scene_id!r} in the store")
    cfg = cfg or KGConfig()
    graph = _Graph(quads)
    if not graph.all(iri.scene_graph_iri(scene_id), _T + "hasAgent"):  # as the SPARQL heads say
        raise NotFoundError(f"scene {scene_id!r} has no CAVs in the store: its graph is not a "
                            "gmark scene graph")
    try:
        scene = graph.scene(scene_id)
        assoc = graph.association(cfg.association)
        ev = build_local_evidence(scene)
        hyps = associate(ev, assoc)
        graph.check_hypotheses(scene_id, [[ev.observations[m].obs_id for m in s]
                                          for s in hyps.support], hyps.xy.tolist())
        hyp_iris = [iri.hypothesis_iri(scene_id, iri.hyp_id(k)) for k in range(len(hyps))]
        chains = [graph.chain(h) for h in hyp_iris]
        frames, predecessor_frame, predecessor = chain_frames(
            chains, hyps.class_index, scene.timestamp_s
        )
        trust = np.array([graph.num(h, _T + "trust") for h in hyp_iris], dtype=np.float64)
        conflicts = np.array([bool(graph.all(h, _T + "conflictsWithEgoFreeSpace"))
                              for h in hyp_iris], dtype=bool)
    except (KeyError, ValueError, TypeError, ArithmeticError) as exc:  # a missing or bad value
        raise stored_graph_error(
            scene_id, f"cannot be read back into its KG ({type(exc).__name__}: {exc})"
        ) from exc
    tracks = [np.array(c[::-1], dtype=np.float64).reshape(-1, 3) if c else _EMPTY_TRACK
              for c in chains]
    n_h = len(hyps)
    age, heading, turn = np.zeros(n_h), hyps.yaw_rad.copy(), np.zeros(n_h)
    velocity = np.full((n_h, 2), np.nan)
    for k, track in enumerate(tracks):  # as kg.temporal.link_history does for its chains
        if len(track):
            m = compute_chain_motion(track, (scene.timestamp_s, *hyps.xy[k]), cfg.temporal)
            age[k], velocity[k], turn[k] = m.age_s, m.velocity_mps, m.turn_rate_rad_s
            if m.heading_rad is not None:
                heading[k] = m.heading_rad
    links = TemporalLinks(frames=frames, predecessor_frame=predecessor_frame,
                          predecessor=predecessor, track_xy=tuple(tracks),
                          age_s=age, track_velocity_mps=velocity, heading_rad=heading,
                          turn_rate_rad_s=turn)
    kg = enrich(ev, hyps, cfg.enrichment, assoc, links)
    return dataclasses.replace(kg, trust=trust, conflicts_ego_free_space=conflicts)


def stored_form(kg: EnrichedKG) -> EnrichedKG:
    """``kg`` reduced to what its scene graph records (the list in the module docstring):
    ``load_kg`` of the stored graph equals this, field by field."""
    scene = kg.scene
    agents = tuple(
        dataclasses.replace(
            a,
            observations=tuple(dataclasses.replace(o, flags=tuple(sorted(set(o.flags))))
                               for o in a.observations),
            trajectory_dt_s=a.trajectory_dt_s if len(a.planned_trajectory)
            else DEFAULT_TRAJECTORY_DT_S,
        )
        for a in scene.agents
    )
    scene = dataclasses.replace(scene, current=dataclasses.replace(scene.current, agents=agents),
                                history=())
    ev = dataclasses.replace(kg.evidence, scene=scene, agents=agents,
                             observations=scene.observations)
    tl = kg.temporal
    chains = [[_row(tl.frames[f], j) for f, j in tl.chain(k)] for k in range(len(kg))]
    frames, predecessor_frame, predecessor = chain_frames(
        chains, kg.hypotheses.class_index, kg.scene.timestamp_s
    )
    temporal = dataclasses.replace(tl, frames=frames, predecessor_frame=predecessor_frame,
                                   predecessor=predecessor)
    return dataclasses.replace(kg, evidence=ev, temporal=temporal)


def _row(frame: FrameHypotheses, j: int) -> ChainRow:
    x, y = frame.xy[j].tolist()
    return (frame.t_s, x, y)


def chain_frames(
    chains: Sequence[Sequence[ChainRow]], class_index: IntArray, now_s: float
) -> tuple[tuple[FrameHypotheses, ...], IntArray, IntArray]:
    """The history frames the chains pass through, oldest first, and the current hypotheses'
    predecessors (frame index, index in it): a frame per timestamp of a chain member, holding
    the members at that time in hypothesis order, with the hypothesis's class (links join equal
    classes only). A chain's members are newest first, each strictly older than the one before
    and than the scene (``now_s``), at finite times (a chain may skip frames: ``kg.temporal``);
    anything else is a ValueError naming the hypothesis."""
    for k, chain in enumerate(chains):
        if chain and not (all(math.isfinite(r[0]) for r in chain) and chain[0][0] < now_s):
            raise ValueError(f"the track states of hypothesis {k} are not all at finite times "
                             f"before the scene's ({now_s})")
        if any(older[0] >= newer[0] for newer, older in itertools.pairwise(chain)):
            raise ValueError(f"the track states of hypothesis {k} do not go strictly back in "
                             "time")
    times = sorted({row[0] for chain in chains for row in chain})
    frame_of = {t: f for f, t in enumerate(times)}
    members: list[list[int]] = [[] for _ in times]  # per frame: the chains through it
    rows: list[list[ChainRow]] = [[] for _ in times]
    where: list[list[tuple[int, int]]] = []  # per chain: (frame, index) of each member
    for k, chain in enumerate(chains):
        at = []
        for row in chain:
            f = frame_of[row[0]]
            at.append((f, len(members[f])))
            members[f].append(k)
            rows[f].append(row)
        where.append(at)
    pred_f: list[list[int]] = [[-1] * len(m) for m in members]
    pred_j: list[list[int]] = [[-1] * len(m) for m in members]
    for at in where:
        for (f, j), (pf, pj) in itertools.pairwise(at):
            pred_f[f][j], pred_j[f][j] = pf, pj
    classes = np.asarray(class_index, dtype=np.int64)
    frames = tuple(
        FrameHypotheses(
            t_s=t,
            xy=np.array([r[1:] for r in rows[f]], dtype=np.float64).reshape(-1, 2),
            class_index=classes[members[f]],
            predecessor_frame=np.array(pred_f[f], dtype=np.int64),
            predecessor=np.array(pred_j[f], dtype=np.int64),
        )
        for f, t in enumerate(times)
    )
    first = [at[0] if at else (-1, -1) for at in where]
    return (
        frames,
        np.array([f for f, _ in first], dtype=np.int64),
        np.array([j for _, j in first], dtype=np.int64),
    )


# ---------------------------------------------------------------- reading the graph

_T = NS
_P = PROV_NS


#: the predicates the evidence is read from (perspectives and relations are derived: skipped)
_READ: Final = frozenset(
    [RDF_TYPE, _P + "wasAttributedTo", _P + "wasDerivedFrom"]
    + [_T + t for t in ("sceneId", "timestamp", "coordinates", "hasAgent", "hasHypothesis",
                        "agentId", "index", "x", "y", "z", "yaw", "vx", "vy", "sensorRange",
                        "latency", "hasPlannedTrajectory", "timeStep", "waypoint", "obsId",
                        "objectClass", "length", "width", "height", "confidence", "trackId",
                        "flag", "usedGate", "gate", "measuredRange", "positionWeighting",
                        "detectorSigma", "detectorSigmaPerMetre", "partnerPoseSigma",
                        "partnerYawSigma", "hypId", "hasPredecessor", "trust",
                        "conflictsWithEgoFreeSpace")]
)


#: AssociationConfig field -> the plan's predicate (gmark: namespace)
_NOISE_TERMS: Final = {"detector_sigma_m": "detectorSigma",
                       "detector_sigma_per_m": "detectorSigmaPerMetre",
                       "partner_pose_sigma_m": "partnerPoseSigma",
                       "partner_yaw_sigma_rad": "partnerYawSigma"}


class _Graph:
    """A scene graph's quads as subject → predicate → objects (the ``_READ`` predicates)."""

    def __init__(self, quads: Sequence[ox.Quad]) -> None:
        self.props: dict[str, dict[str, list[ox.NamedNode | ox.BlankNode | ox.Literal]]] = {}
        read = _READ
        for q in quads:
            p = q.predicate.value
            if p in read:
                node = self.props.setdefault(q.subject.value, {})  # type: ignore[union-attr]
                node.setdefault(p, []).append(q.object)  # type: ignore[arg-type]
        self.typed: dict[str, list[str]] = {}
        for s, props in self.props.items():
            for t in props.get(RDF_TYPE, ()):
                self.typed.setdefault(t.value, []).append(s)

    def all(self, s: str, p: str) -> list[str]:
        return [o.value for o in self.props.get(s, {}).get(p, ())]

    def opt(self, s: str, p: str) -> str | None:
        values = self.all(s, p)
        if len(values) > 1:
            raise ValueError(f"<{s}> has {len(values)} values of <{p}>, one expected")
        return values[0] if values else None

    def one(self, s: str, p: str) -> str:
        value = self.opt(s, p)
        if value is None:
            raise KeyError(f"<{s}> has no <{p}>")
        return value

    def num(self, s: str, p: str) -> float:
        return float(self.one(s, p))

    def opt_pair(self, s: str, px: str, py: str) -> tuple[float, float] | None:
        x, y = self.opt(s, px), self.opt(s, py)
        return None if x is None or y is None else (float(x), float(y))

    def index(self, s: str) -> int:
        value = self.opt(s, _T + "index")
        if value is None:
            raise KeyError(f"<{s}> has no gmark:index: the graph was written before the order of "
                           "agents and detections was recorded; POST the scene again")
        return int(value)

    def scene(self, scene_id: str) -> Scene:
        g = iri.scene_graph_iri(scene_id)
        t = self.num(g, _T + "timestamp")
        coordinates = self.one(g, _T + "coordinates")
        if coordinates not in ("ego", "agent"):
            raise ValueError(f"coordinates {coordinates!r} is neither 'ego' nor 'agent'")
        refs = sorted(self.all(g, _T + "hasAgent"), key=self.index)
        if [self.index(r) for r in refs] != list(range(len(refs))):
            raise ValueError("the CAVs' gmark:index values are not 0, 1, … in the scene")
        obs = self._observations()
        agents = tuple(self._agent(r, t, obs.get(r, [])) for r in refs)
        if sum(a.role == "ego" for a in agents) != 1:
            raise ValueError("the scene does not have exactly one gmark:EgoVehicle")
        ranks = [self.index(o) for a in refs for o in obs.get(a, [])]
        if ranks != list(range(len(self.typed.get(_T + "Detection", [])))):
            raise ValueError("the detections' gmark:index values do not list the agents' "
                             "detections in scene order")
        return Scene(scene_id=self.one(g, _T + "sceneId"), coordinates=coordinates,  # type: ignore[arg-type]
                     current=Frame(timestamp_s=t, agents=agents))

    def _observations(self) -> dict[str, list[str]]:
        """Detection nodes per agent node, in gmark:index order."""
        out: dict[str, list[str]] = {}
        for d in self.typed.get(_T + "Detection", []):
            out.setdefault(self.one(d, _P + "wasAttributedTo"), []).append(d)
        for ds in out.values():
            ds.sort(key=self.index)
        return out

    def _agent(self, ref: str, t_s: float, detections: list[str]) -> Agent:
        role: Role = "ego" if _T + "EgoVehicle" in self.all(ref, RDF_TYPE) else "partner"
        agent_id = self.one(ref, _T + "agentId")
        plan = self.opt(ref, _T + "hasPlannedTrajectory")
        waypoints = np.empty((0, 2))
        dt = DEFAULT_TRAJECTORY_DT_S
        if plan is not None:
            dt = self.num(plan, _T + "timeStep")
            wps = sorted(self.all(plan, _T + "waypoint"), key=self.index)
            if [self.index(w) for w in wps] != list(range(len(wps))):
                raise ValueError(f"the waypoints of <{plan}> are not numbered 0, 1, …")
            waypoints = np.array([(self.num(w, _T + "x"), self.num(w, _T + "y")) for w in wps],
                                 dtype=np.float64).reshape(-1, 2)
        latency = self.opt(ref, _T + "latency")
        pose = Pose2D(x_m=self.num(ref, _T + "x"), y_m=self.num(ref, _T + "y"),
                      yaw_rad=self.num(ref, _T + "yaw"))
        return Agent(
            agent_id=agent_id,
            role=role,
            pose=pose,
            velocity_mps=self.opt_pair(ref, _T + "vx", _T + "vy"),
            sensor_range_m=self.num(ref, _T + "sensorRange"),
            planned_trajectory=waypoints,
            trajectory_dt_s=dt,
            observations=tuple(self._observation(d, agent_id, pose) for d in detections),
            timestamp_s=t_s,
            latency_s=0.0 if latency is None else float(latency),
        )

    def _observation(self, node: str, agent_id: str, pose: Pose2D) -> Observation:
        n = self.num
        x, y = n(node, _T + "x"), n(node, _T + "y")
        measured = self.opt(node, _T + "measuredRange")
        return Observation(
            obs_id=self.one(node, _T + "obsId"),
            agent_id=agent_id,
            cls=_CLASS_OF[self.one(node, _T + "objectClass")],
            x_m=x,
            y_m=y,
            z_m=n(node, _T + "z"),
            length_m=n(node, _T + "length"),
            width_m=n(node, _T + "width"),
            height_m=n(node, _T + "height"),
            yaw_rad=n(node, _T + "yaw"),
            confidence=n(node, _T + "confidence"),
            velocity_mps=self.opt_pair(node, _T + "vx", _T + "vy"),
            track_id=self.opt(node, _T + "trackId"),
            flags=tuple(sorted(set(self.all(node, _T + "flag")))),
            # a graph written before detections carried their range: fused by confidence, which
            # does not read it (association), so the stored pose's distance stands in
            range_m=observer_range(x, y, pose) if measured is None else float(measured),
        )

    def association(self, cfg: AssociationConfig) -> AssociationConfig:
        """``cfg`` with the class gates and position weighting the graph's association plan
        names (if it has one; a plan without a weighting was written with confidence weights)."""
        plans = self.typed.get(_T + "AssociationPlan", [])
        if not plans:
            return cfg
        if len(plans) > 1:
            raise ValueError(f"the graph has {len(plans)} association plans, one expected")
        plan = plans[0]
        gates = {_CLASS_OF[self.one(g, _T + "objectClass")]: self.num(g, _T + "gate")
                 for g in self.all(plan, _T + "usedGate")}
        noise = {field: self.num(plan, _T + term) for field, term in _NOISE_TERMS.items()
                 if self.opt(plan, _T + term) is not None}
        weighting = self.opt(plan, _T + "positionWeighting")
        return dataclasses.replace(
            cfg, gate_m=MappingProxyType({**cfg.gate_m, **gates}),
            position_weights="confidence" if weighting is None else weighting,  # type: ignore[arg-type]
            **noise)

    def check_hypotheses(
        self, scene_id: str, support: list[list[str]], xy: list[list[float]]
    ) -> None:
        """The stored hypotheses must be the ones association finds again: the same ids
        derived from the same detections, at the same (fused) positions."""
        stored = {}
        for h in self.all(iri.scene_graph_iri(scene_id), _T + "hasHypothesis"):
            stored[self.one(h, _T + "hypId")] = (
                *sorted(self.one(o, _T + "obsId") for o in self.all(h, _P + "wasDerivedFrom")),
                self.num(h, _T + "x"), self.num(h, _T + "y"))
        found = {iri.hyp_id(k): (*sorted(s), *p) for k, (s, p) in enumerate(zip(support, xy,
                                                                                 strict=True))}
        if stored != found:
            diff = sorted(set(stored.items()) ^ set(found.items()), key=str)[:3]
            raise ValueError(
                f"association of the stored detections finds {len(found)} hypotheses, the graph "
                f"holds {len(stored)}, and they differ (e.g. {diff}): the graph was changed after "
                "it was written, or built with other settings")

    def chain(self, hyp: str) -> list[ChainRow]:
        """The hypothesis's chain members, newest first."""
        out: list[ChainRow] = []
        node = self.opt(hyp, _T + "hasPredecessor")
        while node is not None:
            if len(out) > len(self.props):
                raise ValueError(f"the temporal chain of <{hyp}> is a cycle")
            out.append((self.num(node, _T + "timestamp"), self.num(node, _T + "x"),
                        self.num(node, _T + "y")))
            node = self.opt(node, _T + "hasPredecessor")
        return out
