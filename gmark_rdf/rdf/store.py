"""The scene store: one interface, one named graph per scene.

Backends: in-memory (``OxigraphStore()``), embedded on-disk (``OxigraphStore(path)``, RocksDB,
locked to one read-write process). A remote SPARQL 1.1 Protocol + Graph Store Protocol backend
implements the same methods (:mod:`gmark_rdf.rdf.remote`, where present).

Writes are atomic per scene: a new scene is inserted in one transaction; re-putting an existing
scene id drops and inserts its graph in one SPARQL update (one transaction).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, Final, Protocol

import pyoxigraph as ox

from gmark_rdf.errors import QueryError
from gmark_rdf.rdf import iri
from gmark_rdf.rdf.materialize import SceneText
from gmark_rdf.rdf.sparql import invalid_query

FORMATS: Final[dict[str, ox.RdfFormat]] = {
    "ttl": ox.RdfFormat.TURTLE,
    "trig": ox.RdfFormat.TRIG,
    "nt": ox.RdfFormat.N_TRIPLES,
    "nq": ox.RdfFormat.N_QUADS,
    "jsonld": ox.RdfFormat.JSON_LD,
}
PREFIXES: Final = {
    "gmark": "https://w3id.org/gmark/ns#",
    "prov": "http://www.w3.org/ns/prov#",
    "sosa": "http://www.w3.org/ns/sosa/",
    "xsd": "http://www.w3.org/2001/XMLSchema#",
    "rdf": "http://www.w3.org/1999/02/22-rdf-syntax-ns#",
}
Row = dict[str, Any]
# A user query's result: solutions, a boolean, or an iterable of triples (CONSTRUCT/DESCRIBE).
RawResult = ox.QuerySolutions | ox.QueryBoolean | Iterable[ox.Triple]


class SceneStore(Protocol):
    """What every backend offers."""

    def put_scene(self, scene_id: str, text: SceneText) -> int: ...
    def delete_scene(self, scene_id: str) -> bool: ...
    def has_scene(self, scene_id: str) -> bool: ...
    def scene_ids(self) -> list[str]: ...
    def triple_count(self, scene_id: str) -> int: ...
    def scene_quads(self, scene_id: str) -> list[ox.Quad]: ...
    def select(self, query: str, bindings: Mapping[str, Any] | None = None) -> list[Row]: ...
    def query_raw(self, query: str) -> RawResult: ...
    def update_raw(self, update: str) -> None: ...
    def close(self) -> None: ...


def serialize_quads(quads: Iterable[ox.Quad], fmt: str) -> bytes:
    """Serialize quads (one scene graph) as ``ttl``, ``trig``, ``nt``, ``nq`` or ``jsonld``."""
    if fmt not in FORMATS:
        raise QueryError(f"unknown format {fmt!r}; accepted: {', '.join(FORMATS)}")
    rdf_format = FORMATS[fmt]
    if rdf_format.supports_datasets:
        data = (
            ox.serialize(quads, format=rdf_format, prefixes=PREFIXES)
            if fmt == "trig"
            else ox.serialize(quads, format=rdf_format)
        )
    else:
        triples = [q.triple for q in quads]
        data = (
            ox.serialize(triples, format=rdf_format, prefixes=PREFIXES)
            if fmt == "ttl"
            else ox.serialize(triples, format=rdf_format)
        )
    return bytes(data or b"")


def checked_graph(scene_id: str, text: SceneText) -> ox.NamedNode:
    """The scene's graph node; ``text`` must be of that graph."""
    graph = iri.scene_graph_iri(scene_id)
    if text.graph != graph:
        raise ValueError(f"the text is of graph <{text.graph}>, not of scene {scene_id!r}")
    return ox.NamedNode(graph)


def select_rows(
    store: ox.Store, query: str, bindings: Mapping[str, Any] | None = None
) -> list[Row]:
    """Rows of a SELECT on a pyoxigraph store, values bound as typed terms (never as text)."""
    subs = {ox.Variable(k): v for k, v in (bindings or {}).items()}
    try:
        result = store.query(query, substitutions=subs)
    except SyntaxError as exc:
        raise invalid_query(exc, query) from exc
    if not isinstance(result, ox.QuerySolutions):
        raise QueryError("select() runs SELECT queries only")
    names = [v.value for v in result.variables]
    return [{n: sol[n] for n in names} for sol in result]


class OxigraphStore:
    """pyoxigraph store: in memory (``path=None``) or on disk at ``path``."""

    def __init__(self, path: str | Path | None = None, *, flush_each_write: bool = True,
                 read_only: bool = False) -> None:
        """``flush_each_write=False`` leaves flushing to the caller (:meth:`flush`), e.g. to
        flush once for a group of concurrent writes; each write is still in RocksDB's
        write-ahead log when it returns (survives a killed process). ``read_only`` opens an
        existing on-disk store beside the process that writes it."""
        self.path = Path(path) if path is not None else None
        self.flush_each_write = flush_each_write and not read_only
        if self.path is None:
            self.store = ox.Store()
        elif read_only:
            self.store = ox.Store.read_only(str(self.path))
        else:
            self.path.mkdir(parents=True, exist_ok=True)
            self.store = ox.Store(str(self.path))
        self._writable = not read_only

    @property
    def persistent(self) -> bool:
        """Whether writes outlive the process (and :meth:`flush` makes them durable)."""
        return self.path is not None

    # -- writes
    def put_scene(self, scene_id: str, text: SceneText) -> int:
        """Store ``text`` as the scene's graph, replacing any previous version atomically."""
        self._apply_put(checked_graph(scene_id, text), text)
        if self.path is not None and self.flush_each_write:
            self.store.flush()
        return text.triples

    def _apply_put(self, graph: ox.NamedNode, text: SceneText) -> None:
        """Put ``text`` into the store: one transaction either way."""
        if self.store.contains_named_graph(graph):
            self.store.update(text.replace_update())
        else:
            text.load_into(self.store)

    def delete_scene(self, scene_id: str) -> bool:
        graph = ox.NamedNode(iri.scene_graph_iri(scene_id))
        if not self.store.contains_named_graph(graph):
            return False
        self.store.remove_graph(graph)
        if self.path is not None and self.flush_each_write:
            self.store.flush()
        return True

    def flush(self) -> None:
        """Write every buffered change to disk (memtables to SST files)."""
        if self.path is not None and self._writable:
            self.store.flush()

    # -- reads
    def has_scene(self, scene_id: str) -> bool:
        """The scene's named graph holds triples (one a CLEAR GRAPH emptied is no scene)."""
        return self._holds_triples(ox.NamedNode(iri.scene_graph_iri(scene_id)))

    def _holds_triples(self, graph: ox.NamedNode) -> bool:
        return next(iter(self.store.quads_for_pattern(None, None, None, graph)), None) is not None

    def scene_ids(self) -> list[str]:
        ids = (
            iri.scene_id_from_graph_iri(g.value)
            for g in self.store.named_graphs()
            if isinstance(g, ox.NamedNode) and self._holds_triples(g)
        )
        return sorted(i for i in ids if i is not None)

    def triple_count(self, scene_id: str) -> int:
        graph = ox.NamedNode(iri.scene_graph_iri(scene_id))
        return sum(1 for _ in self.store.quads_for_pattern(None, None, None, graph))

    def scene_quads(self, scene_id: str) -> list[ox.Quad]:
        graph = ox.NamedNode(iri.scene_graph_iri(scene_id))
        return list(self.store.quads_for_pattern(None, None, None, graph))

    def select(self, query: str, bindings: Mapping[str, Any] | None = None) -> list[Row]:
        """Run a SELECT with typed ``bindings`` (variable name → pyoxigraph term)."""
        return select_rows(self.store, query, bindings)

    def query_raw(self, query: str) -> RawResult:
        """Run any query text (lazy result; all graphs are named graphs, default graph empty)."""
        try:
            return self.store.query(query)
        except SyntaxError as exc:
            raise invalid_query(exc, query) from exc

    def update_raw(self, update: str) -> None:
        """Run a SPARQL Update (one transaction), flushed to disk before returning."""
        try:
            self.store.update(update)
        except SyntaxError as exc:
            raise QueryError(f"the update is not valid SPARQL: {exc}") from exc
        except RuntimeError as exc:  # fails on the data: DROP of a missing graph, …
            raise QueryError(f"the update failed on the data: {exc}") from exc
        if self.path is not None and self.flush_each_write:
            self.store.flush()

    def close(self) -> None:
        self.flush()
        del self.store
