"""The KG pipeline: scene → local evidence → association → temporal links → enrichment, with stage
timings."""

from __future__ import annotations

import time
from dataclasses import dataclass

from gmark_rdf.kg.associate import associate
from gmark_rdf.kg.config import KGConfig
from gmark_rdf.kg.enrich import enrich
from gmark_rdf.kg.evidence import build_local_evidence
from gmark_rdf.kg.model import EnrichedKG
from gmark_rdf.kg.temporal import link_history
from gmark_rdf.scene.model import Scene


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


def build_kg(scene: Scene, cfg: KGConfig | None = None) -> EnrichedKG:
    """The enriched KG of ``scene`` (see :func:`build_kg_timed` for stage timings)."""
    return build_kg_timed(scene, cfg)[0]


_DEFAULT_CONFIG = KGConfig()


def build_kg_timed(scene: Scene, cfg: KGConfig | None = None) -> tuple[EnrichedKG, StageTimings]:
    cfg = cfg or _DEFAULT_CONFIG
    t0 = time.perf_counter()
    ev = build_local_evidence(scene)
    t1 = time.perf_counter()
    hyps = associate(ev, cfg.association)
    t2 = time.perf_counter()
    links = link_history(scene, hyps, ev, cfg.temporal, cfg.association)
    t3 = time.perf_counter()
    kg = enrich(ev, hyps, cfg.enrichment, cfg.association, links)
    t4 = time.perf_counter()
    return kg, StageTimings(
        evidence_ms=(t1 - t0) * 1e3,
        association_ms=(t2 - t1) * 1e3,
        temporal_ms=(t3 - t2) * 1e3,
        enrichment_ms=(t4 - t3) * 1e3,
    )
