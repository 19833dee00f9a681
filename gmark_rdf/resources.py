"""Where the ontology, shapes and queries live: inside an installed wheel, or in a checkout."""

from __future__ import annotations

from functools import cache
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


@cache
def resource_dir(kind: str) -> Path:
    """The folder of ``kind`` (``ontology``, ``shapes`` or ``queries``)."""
    if kind not in ("ontology", "shapes", "queries"):
        raise ValueError(f"unknown resource kind {kind!r}")
    for candidate in (_PACKAGE / "_resources" / kind, _PACKAGE.parent / kind):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(
        f"the {kind}/ folder is missing: reinstall gmark-rdf (pip install .) or run from a checkout"
    )


def ontology_path() -> Path:
    return resource_dir("ontology") / "gmark.ttl"
