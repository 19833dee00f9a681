"""Content negotiation: pick a format from an ``Accept`` header among the ones offered."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Final, TypeVar

from gmark_rdf.errors import GmarkError

T = TypeVar("T")

GRAPH_MEDIA: Final = {  # GET /kg/{id}: media type → serialize_quads format (first = default)
    "text/turtle": "ttl", "application/trig": "trig", "application/n-triples": "nt",
    "application/n-quads": "nq", "application/ld+json": "jsonld",
}


class NotAcceptableError(GmarkError):
    """None of the media types the client accepts can be produced (HTTP 406)."""


def _parse(accept: str) -> list[tuple[str, float, int]]:
    out = []
    for i, part in enumerate(accept.split(",")):
        media, *params = (p.strip() for p in part.split(";"))
        if not media:
            continue
        q = 1.0
        for p in params:
            k, _, v = p.partition("=")
            if k.strip().lower() == "q":
                try:
                    q = float(v)
                except ValueError:
                    q = 0.0
        out.append((media.lower(), q, i))
    return out


def negotiate(accept: str | None, offered: Mapping[str, T]) -> T | None:
    """The offered value best matching ``accept`` (None/empty/``*/*`` → the first offered);
    ``None`` when nothing offered is acceptable."""
    if not accept or not accept.strip():
        return next(iter(offered.values()))
    best: tuple[float, int, int] | None = None
    choice: T | None = None
    for media, q, _order in _parse(accept):
        if q <= 0:
            continue
        for rank, (name, value) in enumerate(offered.items()):
            kind = name.split("/")[0]
            if media in (name, "*/*", f"{kind}/*"):
                specificity = 2 if media == name else 0
                key = (q, specificity, -rank)
                if best is None or key > best:
                    best, choice = key, value
    return choice


def require(accept: str | None, offered: Mapping[str, T]) -> T:
    value = negotiate(accept, offered)
    if value is None:
        raise NotAcceptableError(
            f"cannot produce {accept!r}; acceptable media types: {', '.join(offered)}")
    return value
