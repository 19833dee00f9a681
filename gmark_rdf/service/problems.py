"""The one place that maps domain errors to HTTP statuses, as RFC 9457 problem details."""

from __future__ import annotations

from typing import Any, Final

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from gmark_rdf.errors import (
    ConfigError,
    GmarkError,
    InputError,
    MediaTypeError,
    MessageError,
    ModelsUnavailableError,
    NotFoundError,
    QueryError,
    QueryLimitError,
    SceneError,
    StoredGraphError,
    StoreUnavailableError,
)
from gmark_rdf.service.negotiation import NotAcceptableError
from gmark_rdf.service.operations import ValidationFailedError

PROBLEM_JSON: Final = "application/problem+json"
TYPE_BASE: Final = "https://w3id.org/gmark/problems/"

# (error class, status, type slug, title) — most specific first.
_TABLE: Final[tuple[tuple[type[GmarkError], int, str, str], ...]] = (
    (MediaTypeError, 415, "content-type-mismatch", "Body does not match its Content-Type"),
    (ValidationFailedError, 422, "scene-invalid", "Scene graph does not conform to the shapes"),
    (SceneError, 422, "scene-contract", "Scene JSON breaks the scene contract"),
    (MessageError, 422, "message-refused", "V2X message refused"),
    (QueryError, 400, "query-refused", "SPARQL query refused"),
    (InputError, 400, "bad-input", "Bad input"),
    (NotFoundError, 404, "not-found", "Not found"),
    (NotAcceptableError, 406, "not-acceptable", "Not acceptable"),
    (QueryLimitError, 422, "query-limit", "Query cut off by a limit"),
    (StoreUnavailableError, 503, "store-unavailable", "Store unavailable"),
    (StoredGraphError, 409, "stored-graph-invalid", "Stored scene graph breaks the model"),
    (ModelsUnavailableError, 409, "models-unavailable", "No usable models for the learned heads"),
    (ConfigError, 500, "config", "Configuration error"),
    (GmarkError, 500, "internal", "Internal error"),
)
_HTTP_TITLES: Final = {400: "Bad request", 401: "Unauthorized", 403: "Forbidden",
                       404: "Not found", 405: "Method not allowed", 406: "Not acceptable",
                       413: "Request body too large", 415: "Unsupported media type",
                       422: "Unprocessable request"}


def problem(status: int, slug: str, title: str, detail: str,
            headers: dict[str, str] | None = None, **extra: Any) -> JSONResponse:
    body = {"type": TYPE_BASE + slug, "title": title, "status": status, "detail": detail, **extra}
    return JSONResponse(body, status_code=status, media_type=PROBLEM_JSON, headers=headers)


def error_response(exc: GmarkError, retry_after_s: int) -> JSONResponse:
    status, slug, title = next((st, sl, ti) for cls, st, sl, ti in _TABLE if isinstance(exc, cls))
    extra: dict[str, Any] = {}
    if isinstance(exc, InputError) and exc.problems:
        extra["problems"] = [p.to_dict() for p in exc.problems]
    if isinstance(exc, ValidationFailedError):
        extra["validation"] = exc.report
    headers = {"Retry-After": str(retry_after_s)} if status == 503 else None
    return problem(status, slug, title, str(exc), headers, **extra)


def http_problem(exc: StarletteHTTPException) -> JSONResponse:
    return problem(exc.status_code, f"http-{exc.status_code}",
                   _HTTP_TITLES.get(exc.status_code, "HTTP error"), str(exc.detail),
                   dict(exc.headers or {}))


class BodyLimit:
    """Refuse request bodies over ``max_bytes`` with a 413 problem document: at once for a
    declared Content-Length, while reading for a chunked body (Starlette's own limiter answers
    the first case in plain text, before any handler)."""

    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app, self.max_bytes = app, max_bytes

    def _too_large(self, size: str) -> StarletteHTTPException:
        return StarletteHTTPException(
            413, f"the request body has {size} bytes; at most {self.max_bytes} are accepted")

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = dict(scope["headers"]).get(b"content-length", b"").decode("latin-1")
        if declared.isdigit() and int(declared) > self.max_bytes:
            await http_problem(self._too_large(declared))(scope, receive, send)
            return
        seen = 0

        async def counted() -> Message:
            nonlocal seen
            message = await receive()
            seen += len(message.get("body", b""))
            if seen > self.max_bytes:
                raise self._too_large(f"more than {self.max_bytes}")
            return message

        await self.app(scope, counted, send)


def install(app: FastAPI, retry_after_s: int) -> None:
    """Register the handlers: domain errors, request validation and plain HTTP errors."""

    async def on_domain(_request: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, GmarkError)
        return error_response(exc, retry_after_s)

    async def on_validation(_request: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, RequestValidationError)
        problems = [{"pointer": "/" + "/".join(str(p) for p in e.get("loc", ())),
                     "found": repr(e.get("input"))[:200], "expected": e.get("msg", "")}
                    for e in exc.errors()]
        return problem(422, "request-invalid", "Request does not match the API",
                       "the request's parameters or body are not what this operation accepts",
                       problems=problems)

    async def on_http(_request: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, StarletteHTTPException)
        return http_problem(exc)

    app.add_exception_handler(GmarkError, on_domain)
    app.add_exception_handler(RequestValidationError, on_validation)
    app.add_exception_handler(StarletteHTTPException, on_http)
