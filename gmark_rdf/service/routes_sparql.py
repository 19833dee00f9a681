"""``/sparql``: SPARQL 1.1 Protocol (query via GET / POST form / POST body; update with a token)."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Annotated, Any, Final
from urllib.parse import parse_qs

from fastapi import APIRouter, Header, HTTPException, Query, Request, Response
from fastapi.exceptions import RequestValidationError

from gmark_rdf.service import pages
from gmark_rdf.service.deps import AcceptHeader, RunnerDep, SettingsDep, check_update_allowed
from gmark_rdf.service.negotiation import negotiate
from gmark_rdf.service.schemas import PROBLEM_RESPONSES
from gmark_rdf.service.userquery import (
    BOOLEAN_TYPES,
    GRAPH_TYPES,
    SOLUTION_TYPES,
    QueryRunner,
)

router = APIRouter(tags=["sparql"], responses=PROBLEM_RESPONSES)
_RESULTS = {m: {"schema": {"type": "string"}} for m in (*SOLUTION_TYPES, *GRAPH_TYPES)}
_POST_BODY: dict[str, Any] = {"requestBody": {"content": {
    "application/sparql-query": {"schema": {"type": "string"}},
    "application/sparql-update": {"schema": {"type": "string"}},
    "application/x-www-form-urlencoded": {"schema": {"type": "object", "properties": {
        "query": {"type": "string"}, "update": {"type": "string"}}}}}}}


async def _answer(runner: QueryRunner, text: str, accept: str | None) -> Response:
    out = await runner.query(text, negotiate(accept, SOLUTION_TYPES),
                             negotiate(accept, GRAPH_TYPES), negotiate(accept, BOOLEAN_TYPES))
    return Response(out.body, media_type=out.media_type)


_DATASET_PARAMS: Final = ("default-graph-uri", "named-graph-uri", "using-graph-uri",
                          "using-named-graph-uri")


def _refuse_dataset_params(names: Iterable[str]) -> None:
    """The protocol's dataset parameters are not supported: refused, never silently ignored."""
    given = sorted(set(names) & set(_DATASET_PARAMS))
    if given:
        raise HTTPException(400, f"{', '.join(given)} is not supported: every scene graph is a "
                                 "named graph of the dataset; name graphs in the query (GRAPH "
                                 "<...>, FROM, FROM NAMED) instead")


def wants_page(accept: str | None) -> bool:
    """Whether ``accept`` asks for HTML (a browser) before any result format: ``text/html``
    named with a q-value no lower than the best result type's; ``*/*`` alone is not HTML."""
    return negotiate(accept, {**{m: "results" for m in (*SOLUTION_TYPES, *GRAPH_TYPES)},
                              "text/html": "page", "application/xhtml+xml": "page"}) == "page"


@router.get("/sparql", response_class=Response,
            responses={200: {"content": {**_RESULTS, "text/html": {"schema": {"type": "string"}}}}})
async def sparql_get(request: Request, runner: RunnerDep,
                     query: Annotated[str | None, Query(min_length=1)] = None,
                     accept: AcceptHeader = None) -> Response:
    """Run a read-only query over every scene graph (each a named graph). Asked for
    ``text/html`` (a browser), the SPARQL editor (YASGUI) over this endpoint instead, with
    ``query`` (if given) in the editor; ``query`` is required otherwise."""
    _refuse_dataset_params(request.query_params.keys())
    if wants_page(accept):
        return pages.sparql_page(query)
    if query is None:
        raise RequestValidationError([{"type": "missing", "loc": ("query", "query"),
                                       "msg": "Field required", "input": None}])
    return await _answer(runner, query, accept)


@router.post("/sparql", response_class=Response, openapi_extra=_POST_BODY,
             responses={200: {"content": _RESULTS}, 204: {"description": "update done"}})
async def sparql_post(request: Request, runner: RunnerDep, settings: SettingsDep,
                      accept: AcceptHeader = None,
                      content_type: Annotated[str | None, Header()] = None,
                      authorization: Annotated[str | None, Header()] = None) -> Response:
    """Query (``application/sparql-query`` or form ``query=``) or update (token required)."""
    media = (content_type or "").split(";")[0].strip().lower()
    body = (await request.body()).decode("utf-8", errors="replace")
    _refuse_dataset_params(request.query_params.keys())
    if media == "application/x-www-form-urlencoded":
        form = parse_qs(body, keep_blank_values=True)
        _refuse_dataset_params(form.keys())
        if "update" in form:
            media, body = "application/sparql-update", form["update"][0]
        elif "query" in form:
            media, body = "application/sparql-query", form["query"][0]
        else:
            raise HTTPException(400, "the form needs a query= or an update= field")
    if media == "application/sparql-update":
        check_update_allowed(settings, authorization)
        await runner.update(body)
        return Response(status_code=204)
    if media != "application/sparql-query":
        raise HTTPException(415, "send application/sparql-query, application/sparql-update or "
                                 "an application/x-www-form-urlencoded form")
    return await _answer(runner, body, accept)
