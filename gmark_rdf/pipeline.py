"""The library's front door: scene JSON → enriched KG → RDF text, timed; the calls the CLI and
the service share.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import pyoxigraph as ox

from gmark_rdf.kg import EnrichedKG, KGConfig, build_kg_timed
from gmark_rdf.rdf.materialize import SceneText, text_quads, to_text
from gmark_rdf.rdf.shacl import Level, ValidationReport, validate_text
from gmark_rdf.scene import Scene, parse_scene, parse_scene_text


@dataclass(frozen=True, kw_only=True)  # no slots: quads is a cached_property
class SceneGraph:
    """A built scene: its canonical model, enriched KG, RDF text and per-stage timings (ms)."""

    scene: Scene
    kg: EnrichedKG
    text: SceneText
    timings_ms: dict[str, float] = field(default_factory=dict)

    @cached_property
    def quads(self) -> list[ox.Quad]:
        """The scene graph's quads (parsed from :attr:`text` on first access)."""
        return text_quads(self.text)

    def counts(self) -> dict[str, int]:
        h = self.kg.hypotheses
        return {
            "agents": len(self.scene.agents),
            "observations": len(self.kg.evidence.observations),
            "history_frames": len(self.scene.history),
            "hypotheses": len(h),
            "candidates": int(h.is_candidate.sum()),
            "cooperative": int(self.kg.cooperative.sum()),
            "triples": self.text.triples,
        }


def build_scene_graph(raw: Any, cfg: KGConfig | None = None) -> SceneGraph:
    """Parse (decoded JSON, JSON text or a :class:`Scene`), build the KG and materialize it,
    timing each stage."""
    cfg = cfg or KGConfig()
    t0 = time.perf_counter()
    if isinstance(raw, Scene):
        scene = raw
    elif isinstance(raw, bytes | str):
        scene = parse_scene_text(raw)
    else:
        scene = parse_scene(raw)
    t1 = time.perf_counter()
    kg, stages = build_kg_timed(scene, cfg)
    t2 = time.perf_counter()
    text = to_text(kg)
    t3 = time.perf_counter()
    timings = {"parse_ms": (t1 - t0) * 1e3, **stages.to_dict(), "materialize_ms": (t3 - t2) * 1e3}
    return SceneGraph(scene=scene, kg=kg, text=text, timings_ms=timings)


def validate_scene_graph(sg: SceneGraph, level: Level = "core", engine: str = "pyshacl"
                         ) -> tuple[ValidationReport, float]:
    """SHACL report of a built scene with ``engine`` (see :func:`~gmark_rdf.rdf.shacl.
    resolve_engine`; ``report.engine`` says which ran) and the time it took (ms)."""
    t0 = time.perf_counter()
    report = validate_text(sg.text, level, engine)
    return report, (time.perf_counter() - t0) * 1e3
