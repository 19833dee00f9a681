"""The four G-MARK stages as pure functions over numpy arrays (no RDF here)."""

from gmark_rdf.kg.associate import associate
from gmark_rdf.kg.config import AssociationConfig, EnrichmentConfig, KGConfig
from gmark_rdf.kg.enrich import enrich
from gmark_rdf.kg.evidence import build_local_evidence
from gmark_rdf.kg.features import FeatureTable, compute_features, compute_scene_action_features
from gmark_rdf.kg.model import EnrichedKG, Hypotheses, LocalEvidence, Status, Visibility
from gmark_rdf.kg.pipeline import StageTimings, build_kg, build_kg_timed

__all__ = [
    "AssociationConfig",
    "EnrichedKG",
    "EnrichmentConfig",
    "FeatureTable",
    "Hypotheses",
    "KGConfig",
    "LocalEvidence",
    "StageTimings",
    "Status",
    "Visibility",
    "associate",
    "build_kg",
    "build_kg_timed",
    "build_local_evidence",
    "compute_features",
    "compute_scene_action_features",
    "enrich",
]
