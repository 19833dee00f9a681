"""gmark-rdf: provenance-aware cooperative knowledge graphs for connected automated vehicles."""

__version__ = "0.1.0"
