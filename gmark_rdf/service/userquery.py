"""User SPARQL at ``/sparql``: checked, run under a time limit and a row cap, serialized.

Why threads with a deadline (and not a killable worker process): pyoxigraph has no per-query
timeout, and an on-disk store is locked to one read-write process, so a separate process
could not see the live store. pyoxigraph releases the GIL while it evaluates, so a query runs
in a small dedicated thread pool (``query_workers``) while the event loop and every other
request keep going; results are pulled lazily and the pull stops at the deadline or at
``max_result_rows`` + 1, and the client gets a query-limit error at the deadline at the latest.
Limitation, by design of pyoxigraph: a single blocking step (a huge ORDER BY / GROUP BY /
COUNT) cannot be interrupted, so that thread stays busy until the step ends; it keeps its
pool slot, and when every slot stays taken for ``queue_s`` (``query_queue_s``: a short wait
that absorbs bursts of quick queries) new user queries get 503 + Retry-After instead of
piling up. The remote backend also uses the server's own timeout (``oxigraph serve
--timeout-s``) and the client timeout, and parses every response fully before trusting it.
"""

from __future__ import annotations

import asyncio
import csv
import io
import json
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, Final
from xml.sax.saxutils import escape, quoteattr

import pyoxigraph as ox

from gmark_rdf.errors import QueryLimitError, StoreUnavailableError
from gmark_rdf.rdf.sparql import check_user_query
from gmark_rdf.rdf.store import SceneStore
from gmark_rdf.service.negotiation import NotAcceptableError

XSD_STRING: Final = "http://www.w3.org/2001/XMLSchema#string"
SOLUTION_TYPES: Final = {
    "application/sparql-results+json": "json", "application/json": "json",
    "application/sparql-results+xml": "xml", "application/xml": "xml",
    "text/csv": "csv", "text/tab-separated-values": "tsv",
}
GRAPH_TYPES: Final = {
    "text/turtle": ox.RdfFormat.TURTLE, "application/n-triples": ox.RdfFormat.N_TRIPLES,
    "application/ld+json": ox.RdfFormat.JSON_LD,
}
BOOLEAN_TYPES: Final = {m: f for m, f in SOLUTION_TYPES.items() if f in ("json", "xml")}


def accept_problem(kind: str) -> str:
    """Why a query's result (``graph``, ``solutions`` or ``boolean``) cannot be sent (406)."""
    by_kind: dict[str, Mapping[str, object]] = {
        "graph": GRAPH_TYPES, "solutions": SOLUTION_TYPES, "boolean": BOOLEAN_TYPES}
    what = "a boolean" if kind == "boolean" else kind
    return f"this query returns {what}; acceptable media types: {', '.join(by_kind[kind])}"


_MEDIA: Final = {"json": "application/sparql-results+json",
                 "xml": "application/sparql-results+xml", "csv": "text/csv; charset=utf-8",
                 "tsv": "text/tab-separated-values; charset=utf-8"}


@dataclass(frozen=True, slots=True)
class QueryOutput:
    body: bytes
    media_type: str


class QueryRunner:
    """Runs user queries and updates on ``store`` with the configured limits."""

    def __init__(self, store: SceneStore, *, timeout_s: float, max_rows: int, workers: int,
                 after_update: Callable[[], None] | None = None, queue_s: float = 0.0) -> None:
        self.store = store
        self.queue_s = queue_s
        self._after_update = after_update
        self.timeout_s = timeout_s
        self.max_rows = max_rows
        self._pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="sparql")
        self._slots = threading.BoundedSemaphore(workers)
        self.cut_off = 0

    async def query(self, text: str, solution_fmt: str | None, graph_fmt: ox.RdfFormat | None,
                    boolean_fmt: str | None = "json") -> QueryOutput:
        """Run a read-only query; the formats are the client's choice for each kind of result
        (``None``: nothing acceptable, 406 if the query returns that kind)."""
        check_user_query(text)
        out: QueryOutput = await self._submit(
            lambda deadline, cancel: self._run_query(text, solution_fmt, graph_fmt, boolean_fmt,
                                                     deadline=deadline, cancel=cancel))
        return out

    async def update(self, text: str) -> None:
        check_user_query(text)

        def run(_deadline: float, _cancel: threading.Event) -> None:
            self.store.update_raw(text)
            if self._after_update is not None:
                self._after_update()

        await self._submit(run)

    async def _submit(self, fn: Callable[[float, threading.Event], Any]) -> Any:
        if not self._slots.acquire(blocking=False):
            # wait a little for a slot without blocking the event loop, then give up
            give_up = time.monotonic() + self.queue_s
            while not self._slots.acquire(blocking=False):
                if time.monotonic() >= give_up:
                    raise StoreUnavailableError("every SPARQL worker is busy; retry later")
                await asyncio.sleep(0.002)
        cancel = threading.Event()
        deadline = time.monotonic() + self.timeout_s
        fut = self._pool.submit(fn, deadline, cancel)
        fut.add_done_callback(lambda _f: self._slots.release())
        try:
            out = await asyncio.wait_for(asyncio.wrap_future(fut), timeout=self.timeout_s)
            return out
        except TimeoutError:
            cancel.set()
            self.cut_off += 1
            raise QueryLimitError(
                f"the query ran past the {self.timeout_s:g} s time limit and was cut off; "
                "narrow it (GRAPH, LIMIT, more selective patterns)") from None

    def _run_query(self, text: str, solution_fmt: str | None, graph_fmt: ox.RdfFormat | None,
                   boolean_fmt: str | None,
                   *, deadline: float, cancel: threading.Event) -> QueryOutput:
        result: Any = self.store.query_raw(text)
        try:
            return self._serialize(result, solution_fmt, graph_fmt, boolean_fmt, deadline,
                                   cancel)
        except Exception as exc:  # drop the frames that hold pyoxigraph objects with it
            raise exc.with_traceback(None) from None
        finally:
            result = None  # pyoxigraph results must be dropped on the thread that made them

    def _serialize(self, result: Any, solution_fmt: str | None, graph_fmt: ox.RdfFormat | None,
                   boolean_fmt: str | None, deadline: float, cancel: threading.Event
                   ) -> QueryOutput:
        if isinstance(result, ox.QueryBoolean):  # SPARQL's CSV/TSV formats have no booleans
            if boolean_fmt is None:
                raise NotAcceptableError(accept_problem("boolean"))
            return QueryOutput(serialize_boolean(bool(result), boolean_fmt), _MEDIA[boolean_fmt])
        if isinstance(result, ox.QuerySolutions) or hasattr(result, "variables"):
            if solution_fmt is None:
                raise NotAcceptableError(accept_problem("solutions"))
            names = [v.value for v in result.variables]
            rows = [[sol[n] for n in names] for sol in self._capped(result, deadline, cancel)]
            return QueryOutput(serialize_solutions(names, rows, solution_fmt), _MEDIA[solution_fmt])
        if graph_fmt is None:
            raise NotAcceptableError(accept_problem("graph"))
        triples = list(self._capped(result, deadline, cancel))
        body = ox.serialize(triples, format=graph_fmt) or b""
        return QueryOutput(bytes(body), graph_fmt.media_type)

    def _capped(self, items: Iterable[Any], deadline: float, cancel: threading.Event
                ) -> list[Any]:
        out = []
        for item in items:
            if cancel.is_set() or time.monotonic() > deadline:
                raise QueryLimitError("the query ran past its time limit and was cut off")
            out.append(item)
            if len(out) > self.max_rows:
                self.cut_off += 1
                raise QueryLimitError(
                    f"the query returns more than {self.max_rows} results (the row cap); "
                    "add LIMIT/OFFSET to page through them")
        return out

    def close(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)


# ---------------------------------------------------------------- results serialization

def _json_term(t: Any) -> dict[str, Any]:
    if isinstance(t, ox.NamedNode):
        return {"type": "uri", "value": t.value}
    if isinstance(t, ox.BlankNode):
        return {"type": "bnode", "value": t.value}
    if isinstance(t, ox.Literal):
        d: dict[str, Any] = {"type": "literal", "value": t.value}
        if t.language:
            d["xml:lang"] = t.language
        elif t.datatype.value != XSD_STRING:
            d["datatype"] = t.datatype.value
        return d
    if isinstance(t, ox.Triple):
        return {"type": "triple", "value": {"subject": _json_term(t.subject),
                                            "predicate": _json_term(t.predicate),
                                            "object": _json_term(t.object)}}
    raise TypeError(f"unexpected term {t!r}")


def _xml_term(t: Any) -> str:
    if isinstance(t, ox.NamedNode):
        return f"<uri>{escape(t.value)}</uri>"
    if isinstance(t, ox.BlankNode):
        return f"<bnode>{escape(t.value)}</bnode>"
    if isinstance(t, ox.Literal):
        if t.language:
            return f"<literal xml:lang={quoteattr(t.language)}>{escape(t.value)}</literal>"
        if t.datatype.value != XSD_STRING:
            return f"<literal datatype={quoteattr(t.datatype.value)}>{escape(t.value)}</literal>"
        return f"<literal>{escape(t.value)}</literal>"
    return (f"<triple><subject>{_xml_term(t.subject)}</subject><predicate>"
            f"{_xml_term(t.predicate)}</predicate><object>{_xml_term(t.object)}</object></triple>")


def _csv_term(t: Any) -> str:
    if t is None:
        return ""
    if isinstance(t, ox.BlankNode):
        return f"_:{t.value}"
    if isinstance(t, ox.NamedNode | ox.Literal):
        return t.value
    return str(t)


def serialize_solutions(names: list[str], rows: list[list[Any]], fmt: str) -> bytes:
    """SPARQL 1.1 results as ``json``, ``xml``, ``csv`` or ``tsv`` (W3C result formats)."""
    if fmt == "json":
        bindings = [{n: _json_term(v) for n, v in zip(names, row, strict=True) if v is not None}
                    for row in rows]
        return json.dumps({"head": {"vars": names}, "results": {"bindings": bindings}},
                          ensure_ascii=False).encode()
    if fmt == "xml":
        head = "".join(f"<variable name={quoteattr(n)}/>" for n in names)
        body = "".join(
            "<result>" + "".join(f"<binding name={quoteattr(n)}>{_xml_term(v)}</binding>"
                                 for n, v in zip(names, row, strict=True) if v is not None)
            + "</result>" for row in rows)
        return ('<?xml version="1.0"?><sparql xmlns="http://www.w3.org/2005/sparql-results#">'
                f"<head>{head}</head><results>{body}</results></sparql>").encode()
    if fmt == "csv":
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\r\n")
        w.writerow(names)
        w.writerows([_csv_term(v) for v in row] for row in rows)
        return buf.getvalue().encode()
    if fmt == "tsv":
        lines = ["\t".join("?" + n for n in names)]
        lines += ["\t".join("" if v is None else str(v) for v in row) for row in rows]
        return ("\n".join(lines) + "\n").encode()
    raise ValueError(f"unknown results format {fmt!r}")


def serialize_boolean(value: bool, fmt: str) -> bytes:
    if fmt == "xml":
        return ('<?xml version="1.0"?><sparql xmlns="http://www.w3.org/2005/sparql-results#">'
                f"<head/><boolean>{str(value).lower()}</boolean></sparql>").encode()
    return json.dumps({"head": {}, "boolean": value}).encode()
