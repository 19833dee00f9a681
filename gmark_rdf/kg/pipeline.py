"""The KG pipeline: scene → local evidence → association → temporal links → enrichment, with stage
timings.

Association and temporal links read the observations only (current frame and history), never an
agent's pose or plan, so they are the same for every what-if edit of a scene's agents (a
question's asker location and plan, ``scene.edit.with_agent_state``) — and they are most of the
KG's cost (the history frames are each associated and linked). ``track_hypotheses`` computes them
as one value, ``TrackedHypotheses``, that ``build_kg(edited, tracked=...)`` reuses for any scene
with the very same observation and history objects (checked: another scene is a ``ValueError``);
``track_hypotheses_once`` keeps it with the scene object (``Scene.derived``), so all the views of
one frame built from one parsed scene share it. ``build_kg`` alone computes everything afresh.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from gmark_rdf.kg.associate import associate
from gmark_rdf.kg.config import AssociationConfig, KGConfig, TemporalConfig
from gmark_rdf.kg.enrich import enrich
from gmark_rdf.kg.evidence import build_local_evidence
from gmark_rdf.kg.model import EnrichedKG, Hypotheses, TemporalLinks
from gmark_rdf.kg.temporal import link_history
from gmark_rdf.scene.model import Frame, Observation, Scene


@dataclass(frozen=True, slots=True, kw_only=True)
class StageTimings:
    """Wall time of each stage, milliseconds."""

    evidence_ms: float
    association_ms: float
    temporal_ms: float
    enrichment_ms: float

    def to_dict(self) -> dict[str, float]:
        return {
            "evidence_ms": self.evidence_ms,
            "association_ms": self.association_ms,
            "temporal_ms": self.temporal_ms,
            "enrichment_ms": self.enrichment_ms,
        }


@dataclass(frozen=True, slots=True, kw_only=True)
class TrackedHypotheses:
    """The current frame's hypotheses and their links into the history, with the observations
    and configs they were computed from (the objects themselves: what ``check`` compares)."""

    scene_id: str
    t_s: float
    agent_ids: tuple[str, ...]
    observations: tuple[tuple[Observation, ...], ...]  # each agent's, in scene order
    history: tuple[Frame, ...]
    association: AssociationConfig
    temporal: TemporalConfig
    hypotheses: Hypotheses
    links: TemporalLinks

    def check(self, scene: Scene, cfg: KGConfig) -> None:
        """ValueError unless ``scene`` has these very observation and history objects (it is
        the scene they were computed from, or an edit of its agents) and ``cfg`` these configs."""
        agents = scene.current.agents
        same = (
            scene.history is self.history
            and scene.scene_id == self.scene_id
            and scene.timestamp_s == self.t_s
            and tuple(a.agent_id for a in agents) == self.agent_ids
            and all(a.observations is o for a, o in zip(agents, self.observations, strict=True))
        )
        if not same:
            raise ValueError(
                f"the tracked hypotheses of scene {self.scene_id!r} were computed from other "
                f"observations than scene {scene.scene_id!r} has; compute them from this scene "
                "(track_hypotheses) or build its KG without them"
            )
        if cfg.association != self.association or cfg.temporal != self.temporal:
            raise ValueError(
                "the tracked hypotheses were computed with another association or temporal "
                "config than the KG's; compute them with the KG's config"
            )


_DEFAULT_CONFIG = KGConfig()


def track_hypotheses(scene: Scene, cfg: KGConfig | None = None) -> TrackedHypotheses:
    """Association and temporal links of ``scene`` (see the module docstring)."""
    cfg = cfg or _DEFAULT_CONFIG
    ev = build_local_evidence(scene)
    hyps = associate(ev, cfg.association)
    links = link_history(scene, hyps, ev, cfg.temporal, cfg.association)
    _read_only(hyps, links)  # shared by every KG built from them: none may write into another's
    return TrackedHypotheses(
        scene_id=scene.scene_id,
        t_s=scene.timestamp_s,
        agent_ids=tuple(a.agent_id for a in scene.agents),
        observations=tuple(a.observations for a in scene.agents),
        history=scene.history,
        association=cfg.association,
        temporal=cfg.temporal,
        hypotheses=hyps,
        links=links,
    )


def _read_only(*values: object) -> None:
    """Every numpy array in ``values`` (dataclasses and tuples of them, recursively) read-only."""
    for v in values:
        if isinstance(v, np.ndarray):
            v.setflags(write=False)
        elif isinstance(v, tuple):
            _read_only(*v)
        elif dataclasses.is_dataclass(v) and not isinstance(v, type):
            _read_only(*(getattr(v, f.name) for f in dataclasses.fields(v)))


def track_hypotheses_once(scene: Scene, cfg: KGConfig | None = None) -> TrackedHypotheses:
    """:func:`track_hypotheses`, computed once per scene object and kept with it."""
    cfg = cfg or _DEFAULT_CONFIG
    key = ("kg.track_hypotheses", repr(cfg.association), repr(cfg.temporal))
    return scene.derived(key, lambda s: track_hypotheses(s, cfg))


def build_kg(
    scene: Scene, cfg: KGConfig | None = None, *, tracked: TrackedHypotheses | None = None
) -> EnrichedKG:
    """The enriched KG of ``scene`` (see :func:`build_kg_timed` for stage timings); ``tracked``:
    its association and temporal links, already computed (``track_hypotheses``)."""
    return build_kg_timed(scene, cfg, tracked=tracked)[0]


def build_kg_timed(
    scene: Scene, cfg: KGConfig | None = None, *, tracked: TrackedHypotheses | None = None
) -> tuple[EnrichedKG, StageTimings]:
    cfg = cfg or _DEFAULT_CONFIG
    if tracked is not None:
        tracked.check(scene, cfg)
    t0 = time.perf_counter()
    ev = build_local_evidence(scene)
    t1 = time.perf_counter()
    hyps = associate(ev, cfg.association) if tracked is None else tracked.hypotheses
    t2 = time.perf_counter()
    links = (
        link_history(scene, hyps, ev, cfg.temporal, cfg.association)
        if tracked is None
        else tracked.links
    )
    t3 = time.perf_counter()
    kg = enrich(ev, hyps, cfg.enrichment, cfg.association, links)
    t4 = time.perf_counter()
    return kg, StageTimings(
        evidence_ms=(t1 - t0) * 1e3,
        association_ms=(t2 - t1) * 1e3,
        temporal_ms=(t3 - t2) * 1e3,
        enrichment_ms=(t4 - t3) * 1e3,
    )
