"""Remote scene store over the SPARQL 1.1 Protocol and the Graph Store Protocol (httpx).

Works with any conforming server; tested against ``oxigraph serve`` (``/query``, ``/update``,
``/store``). Writes: ``PUT /store?graph=<scene graph>`` with N-Triples is an atomic replace of
the scene's named graph on Oxigraph and is acknowledged only after the server answered 2xx.

Reads parse the whole response before trusting it: a timed-out Oxigraph query can answer HTTP
200 with truncated JSON, which surfaces here as :class:`QueryLimitError`, never as a short result.

Library queries with typed bindings (``select(q, {"scene": <graph>, ...})``) are never rewritten
as text: the scene's graph is fetched with one GSP GET and the query runs on it in an in-memory
pyoxigraph store with real ``substitutions`` (exactly the embedded semantics, subqueries
included). Unbound queries are sent to the server as they are.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import httpx
import pyoxigraph as ox

from gmark_rdf.errors import QueryError, QueryLimitError, StoreUnavailableError
from gmark_rdf.rdf import iri
from gmark_rdf.rdf.materialize import SceneText
from gmark_rdf.rdf.sparql import invalid_query
from gmark_rdf.rdf.store import RawResult, Row, checked_graph, select_rows

_NT = "application/n-triples"
_JSON = "application/sparql-results+json"


class RemoteStore:
    """A :class:`~gmark_rdf.rdf.store.SceneStore` on a SPARQL 1.1 Protocol + GSP server."""

    def __init__(
        self,
        base_url: str,
        *,
        timeout_s: float = 10.0,
        query_timeout_s: float | None = None,
        max_response_bytes: int = 256 << 20,
        query_path: str = "/query",
        update_path: str = "/update",
        store_path: str = "/store",
        client: httpx.Client | None = None,
    ) -> None:
        self.base_url = base_url.rstrip("/")
        self._query_url = self.base_url + query_path
        self._update_url = self.base_url + update_path
        self._store_url = self.base_url + store_path
        self.query_timeout_s = query_timeout_s
        self.max_response_bytes = max_response_bytes
        self.client = client or httpx.Client(timeout=httpx.Timeout(timeout_s), trust_env=False)

    # -- transport
    def _request(self, method: str, url: str, *, query: bool = False, update: bool = False,
                 **kw: Any) -> httpx.Response:
        try:
            resp = self.client.request(method, url, **kw)
        except httpx.TimeoutException as exc:
            if query:
                raise QueryLimitError("the store did not answer the query in time") from exc
            raise StoreUnavailableError(
                f"the store at {self.base_url} timed out; retry later"
            ) from exc
        except httpx.TransportError as exc:
            raise StoreUnavailableError(
                f"the store at {self.base_url} cannot be reached ({type(exc).__name__}); "
                "retry later"
            ) from exc
        if resp.status_code == 500 and update:  # Oxigraph: an update that fails on the data
            raise QueryError(f"the update failed on the data: {resp.text[:500]}")
        if resp.status_code >= 500 or resp.status_code in (408, 429):
            raise StoreUnavailableError(
                f"the store at {self.base_url} answered {resp.status_code}; retry later"
            )
        if resp.status_code == 400 and query:
            raise QueryError(f"the store refused the query: {resp.text[:500]}")
        return resp

    def _check(self, resp: httpx.Response, what: str) -> None:
        if not resp.is_success:
            raise StoreUnavailableError(
                f"the store refused to {what} ({resp.status_code}: {resp.text[:200]})"
            )

    def _graph_params(self, scene_id: str) -> dict[str, str]:
        return {"graph": iri.scene_graph_iri(scene_id)}

    # -- writes
    def put_scene(self, scene_id: str, text: SceneText) -> int:
        checked_graph(scene_id, text)
        resp = self._request(
            "PUT",
            self._store_url,
            params=self._graph_params(scene_id),
            content=text.turtle(),
            headers={"Content-Type": "text/turtle"},
        )
        self._check(resp, "store the scene")
        return text.triples

    def delete_scene(self, scene_id: str) -> bool:
        resp = self._request("DELETE", self._store_url, params=self._graph_params(scene_id))
        if resp.status_code == 404:
            return False
        self._check(resp, "delete the scene")
        return True

    # -- reads
    def _select_json(self, query: str) -> list[Row]:
        result = self._parse_results(self._post_query(query, _JSON).content)
        if not isinstance(result, ox.QuerySolutions):
            raise QueryError("expected SELECT results")
        names = [v.value for v in result.variables]
        try:
            return [{n: sol[n] for n in names} for sol in result]
        except SyntaxError as exc:
            raise QueryLimitError(f"the store sent an incomplete result ({exc})") from exc

    def _post_query(self, query: str, accept: str) -> httpx.Response:
        resp = self._request(
            "POST",
            self._query_url,
            query=True,
            content=query.encode(),
            headers={"Content-Type": "application/sparql-query", "Accept": accept},
        )
        self._check(resp, "run the query")
        return resp

    def _post_user_query(self, query: str, accept: str) -> bytes:
        """POST a user query and read its (streamed) answer under a deadline and a byte cap;
        closing the connection early makes the server drop the query."""
        deadline = None if self.query_timeout_s is None else time.monotonic() + self.query_timeout_s
        headers = {"Content-Type": "application/sparql-query", "Accept": accept}
        chunks: list[bytes] = []
        size = 0
        try:
            with self.client.stream(
                "POST", self._query_url, content=query.encode(), headers=headers
            ) as resp:
                if resp.status_code >= 500 or resp.status_code in (408, 429):
                    raise StoreUnavailableError(
                        f"the store at {self.base_url} answered {resp.status_code}; retry later"
                    )
                if not resp.is_success:
                    resp.read()
                    raise QueryError(f"the store refused the query: {resp.text[:500]}")
                for chunk in resp.iter_bytes():
                    chunks.append(chunk)
                    size += len(chunk)
                    if deadline is not None and time.monotonic() > deadline:
                        raise QueryLimitError("the query ran past its time limit and was cut off")
                    if size > self.max_response_bytes:
                        raise QueryLimitError("the query's answer is larger than the size cap")
        except httpx.TimeoutException as exc:
            raise QueryLimitError("the store did not answer the query in time") from exc
        except httpx.TransportError as exc:
            raise StoreUnavailableError(
                f"the store at {self.base_url} cannot be reached ({type(exc).__name__}); "
                "retry later"
            ) from exc
        return b"".join(chunks)

    @staticmethod
    def _parse_results(data: bytes) -> ox.QuerySolutions | ox.QueryBoolean:
        try:
            return ox.parse_query_results(data, format=ox.QueryResultsFormat.JSON)
        except SyntaxError as exc:
            raise QueryLimitError(f"the store sent an incomplete result ({exc})") from exc

    def has_scene(self, scene_id: str) -> bool:
        g = ox.NamedNode(iri.scene_graph_iri(scene_id))
        result = self._parse_results(
            # a scene is a named graph holding triples: one a CLEAR GRAPH emptied is none
            self._post_query(f"ASK {{ GRAPH {g} {{ ?s ?p ?o }} }}", _JSON).content
        )
        return bool(result)

    def scene_ids(self) -> list[str]:
        rows = self._select_json(
            "SELECT ?g WHERE { GRAPH ?g { } FILTER EXISTS { GRAPH ?g { ?s ?p ?o } } }"
        )
        ids = (
            iri.scene_id_from_graph_iri(r["g"].value)
            for r in rows
            if isinstance(r["g"], ox.NamedNode)
        )
        return sorted(i for i in ids if i is not None)

    def triple_count(self, scene_id: str) -> int:
        g = ox.NamedNode(iri.scene_graph_iri(scene_id))
        rows = self._select_json(f"SELECT (COUNT(*) AS ?n) WHERE {{ GRAPH {g} {{ ?s ?p ?o }} }}")
        return int(rows[0]["n"].value) if rows else 0

    def scene_quads(self, scene_id: str) -> list[ox.Quad]:
        graph = ox.NamedNode(iri.scene_graph_iri(scene_id))
        resp = self._request(
            "GET", self._store_url, params=self._graph_params(scene_id), headers={"Accept": _NT}
        )
        if resp.status_code == 404:
            return []
        self._check(resp, "read the scene")
        try:
            triples = list(ox.parse(resp.content, format=ox.RdfFormat.N_TRIPLES))
        except SyntaxError as exc:
            raise StoreUnavailableError(f"the store sent an incomplete graph ({exc})") from exc
        return [ox.Quad(t.subject, t.predicate, t.object, graph) for t in triples]

    def select(self, query: str, bindings: Mapping[str, Any] | None = None) -> list[Row]:
        if not bindings:
            return self._select_json(query)
        scene = bindings.get("scene")
        sid = iri.scene_id_from_graph_iri(scene.value) if isinstance(scene, ox.NamedNode) else None
        if sid is None:
            raise QueryError("remote select() with bindings needs ?scene bound to a scene graph")
        local = ox.Store()
        local.extend(self.scene_quads(sid))
        return select_rows(local, query, bindings)

    def query_raw(self, query: str) -> RawResult:
        """Run a user query on the server; the response is parsed completely before returning."""
        if _is_graph_query(query):
            data = self._post_user_query(query, _NT)
            try:
                return list(ox.parse(data, format=ox.RdfFormat.N_TRIPLES))
            except SyntaxError as exc:
                raise QueryLimitError(f"the store sent an incomplete result ({exc})") from exc
        result = self._parse_results(self._post_user_query(query, _JSON))
        if isinstance(result, ox.QueryBoolean):
            return result
        try:  # materialize now so a truncated document fails here, not half-way through
            rows = list(result)
        except SyntaxError as exc:
            raise QueryLimitError(f"the store sent an incomplete result ({exc})") from exc
        return _Solutions(result.variables, rows)

    def update_raw(self, update: str) -> None:
        resp = self._request(
            "POST",
            self._update_url,
            query=True,
            update=True,
            content=update.encode(),
            headers={"Content-Type": "application/sparql-update"},
        )
        if resp.status_code == 400:
            raise QueryError(f"the store refused the update: {resp.text[:500]}")
        self._check(resp, "run the update")

    def ping(self) -> None:
        """Raise :class:`StoreUnavailableError` unless the server answers a trivial query."""
        self._parse_results(self._post_query("ASK {}", _JSON).content)

    def close(self) -> None:
        self.client.close()


class _Solutions(list):  # type: ignore[type-arg]
    """Fully parsed solutions with their variables (like ``ox.QuerySolutions``, re-iterable)."""

    def __init__(self, variables: list[ox.Variable], rows: list[ox.QuerySolution]) -> None:
        super().__init__(rows)
        self.variables = variables


def _is_graph_query(query: str) -> bool:
    """True for CONSTRUCT/DESCRIBE (decided by pyoxigraph's parser on an empty store)."""
    try:
        result = ox.Store().query(query)
    except SyntaxError as exc:
        raise invalid_query(exc, query) from exc
    return isinstance(result, ox.QueryTriples)
