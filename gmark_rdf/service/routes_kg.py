"""``/kg``: ingest, list, read (content negotiation), delete, validate, answer, trace,
overview."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, HTTPException, Query, Request, Response
from fastapi.responses import JSONResponse

from gmark_rdf.rdf import iri
from gmark_rdf.service.deps import AcceptHeader, ServiceDep, SettingsDep
from gmark_rdf.service.negotiation import GRAPH_MEDIA, require
from gmark_rdf.service.operations import IngestOptions, parse_tasks
from gmark_rdf.service.overview import scene_overview
from gmark_rdf.service.schemas import (
    PROBLEM_RESPONSES,
    AnswerOut,
    IngestOut,
    OverviewOut,
    SceneListOut,
    TraceOut,
    ValidationOut,
    scene_body_schema,
)

router = APIRouter(tags=["kg"], responses=PROBLEM_RESPONSES)
MESSAGE_SET_MEDIA = "application/vnd.gmark.v2x+json"  # = gmark_rdf.comm.envelope.MEDIA_TYPE
_GRAPH_CONTENT = {m: {"schema": {"type": "string"}} for m in GRAPH_MEDIA}
Semantics = Literal["corrected", "official"]  # the answers' query parameters, GET and POST
Heads = Literal["learned", "rules"] | None
_BROKEN_GRAPH = ("the stored graph breaks the model (a SPARQL update changed it): "
                 "GET /kg/{scene_id}/validation")


def _conflict(description: str) -> dict[int | str, dict[str, Any]]:
    """A 409 problem response of ``description`` (OpenAPI)."""
    problem = PROBLEM_RESPONSES[400]["content"]["application/problem+json"]["schema"]
    return {409: {"description": description,
                  "content": {"application/problem+json": {"schema": problem}}}}


@router.post("/kg", status_code=201, response_model=IngestOut,
             openapi_extra={"requestBody": scene_body_schema()},
             responses={415: {"description": "the body is not sent as application/json (a "
                                             "scene) or application/vnd.gmark.v2x+json (a "
                                             "message set), or is evidently the other one of "
                                             "the two (content-type-mismatch)"}})
async def post_scene(request: Request, service: ServiceDep, settings: SettingsDep,
                     validate: bool | None = None, answers: str | None = None,
                     asker: str | None = None, semantics: Semantics = "corrected",
                     heads: Heads = None, trust: bool = True) -> JSONResponse:
    """Build, validate (core shapes unless ``validate=false``), store durably, answer.

    ``answers`` (``q1,q5`` or ``all``) are answered once stored for ``asker`` as ``GET
    /kg/{id}/answers/{task}`` answers them (same ``semantics``, ``heads`` and ``trust``, same
    defaults); the response's ``heads`` says which answered. Unusable learned heads refuse the
    request (409) before anything is stored.

    The body is a scene JSON (``application/json``) or a set of V2X evidence messages
    (``application/vnd.gmark.v2x+json``, written by ``gmark msg encode``), decoded into one; a
    refused message is a 422 problem naming the message and field, and nothing is stored.

    The body is read as it is and decoded in the ingest worker, with the scene contract's
    problem list for JSON that does not parse (FastAPI's own body parsing answered that with
    a bare 400 and decoded the JSON in the server process)."""
    kind = request.headers.get("content-type", "application/json").split(";")[0].strip().lower()
    if kind != "application/json" and not kind.endswith("+json"):
        raise HTTPException(415, f"send the scene as application/json, or a message set as "
                                 f"{MESSAGE_SET_MEDIA}, not {kind!r} (curl: -H 'Content-Type: "
                                 "application/json' --data-binary @scene.json)")
    opts = IngestOptions(validate=settings.validate_default if validate is None else validate,
                         level=settings.validation_level, tasks=parse_tasks(answers), asker=asker,
                         semantics=semantics, heads=heads, messages=kind == MESSAGE_SET_MEDIA,
                         trust=trust)
    out = await service.ingest_async(await request.body(), opts)
    return JSONResponse(out, status_code=201, headers={"Location": scene_path(out["scene_id"])})


def scene_path(scene_id: str) -> str:
    """``/kg/<id>``, segments percent-encoded; ``.`` and ``..`` as ``%2E`` (clients would
    resolve them away)."""
    return "/kg/" + "/".join(iri.seg(part, ":") for part in scene_id.split("/"))


def _shadowed(service: ServiceDep, scene_id: str, rest: str) -> str | None:
    """The scene id a sub-resource path spells when no scene ``scene_id`` is stored but the
    whole path is a stored scene's id (ids may contain ``/validation``, ``/answers/q1``, …)."""
    full = f"{scene_id}/{rest}"
    has = service.store.has_scene
    return full if has(full) and not has(scene_id) else None


@router.get("/kg", response_model=SceneListOut)
def list_scenes(service: ServiceDep, settings: SettingsDep,
                offset: Annotated[int, Query(ge=0)] = 0,
                limit: Annotated[int, Query(ge=1, le=1000)] = 100) -> dict[str, Any]:
    return service.list_scenes(offset, min(limit, settings.max_page))


@router.get("/kg/{scene_id:path}/validation", response_model=ValidationOut,
            responses={200: {"content": {"text/turtle": {"schema": {"type": "string"}}}}})
def get_validation(scene_id: str, service: ServiceDep, settings: SettingsDep,
                   accept: AcceptHeader = None,
                   level: Literal["core", "full"] | None = None) -> Response:
    """The SHACL report of a stored scene: JSON summary, or the report graph as Turtle."""
    if (full := _shadowed(service, scene_id, "validation")) is not None:
        return get_scene(full, service, accept)
    fmt = require(accept, {"application/json": "json", "text/turtle": "ttl"})
    report = service.validate(scene_id, level or settings.validation_level)
    if fmt == "ttl":
        return Response(report.to_turtle(), media_type="text/turtle")
    return JSONResponse(report.to_dict())


@router.get("/kg/{scene_id:path}/answers/{task}", response_model=AnswerOut,
            response_model_exclude_unset=True,
            responses=_conflict("the stored graph breaks the model, or heads=learned has no "
                                "usable model file"))
def get_answer(scene_id: str, task: str, service: ServiceDep, accept: AcceptHeader = None,
               asker: str | None = None, semantics: Semantics = "corrected",
               heads: Heads = None, trust: bool = True) -> Any:
    """Answer ``task`` (q1 … q9) for ``asker`` (default: the ego): the sentence, the objects
    traced to their hypotheses, and the task's own fields (q5/q7 futures and actions, q6
    notability, q8 classes, q9 waypoints). ``semantics``: corrected (what the asker should be
    told) or official (what the V2V-GoT-QA labels mean); ``heads``: learned (the installed
    models) or rules, by default learned when models are installed; ``trust``: the heads use the
    KG's trust (default; the rule heads leave out hypotheses that conflict with the ego's free
    space, the learned ones get the trust features), ``trust=false``: they do not."""
    if (full := _shadowed(service, scene_id, f"answers/{task}")) is not None:
        return get_scene(full, service, accept)
    return service.answer(scene_id, task, asker, semantics, heads, trust)


@router.get("/kg/{scene_id:path}/overview", response_model=OverviewOut,
            responses=_conflict(_BROKEN_GRAPH))
def get_overview(scene_id: str, service: ServiceDep, accept: AcceptHeader = None) -> Any:
    """The scene as the viewer draws it: CAVs (pose, range, plan) and hypotheses (box,
    scores, provenance, visibility per CAV, relations per CAV)."""
    if (full := _shadowed(service, scene_id, "overview")) is not None:
        return get_scene(full, service, accept)
    return scene_overview(service.store, scene_id)


@router.get("/kg/{scene_id:path}/hypotheses/{hyp_id}", response_model=TraceOut,
            responses=_conflict(_BROKEN_GRAPH))
def get_hypothesis(scene_id: str, hyp_id: str, service: ServiceDep,
                   accept: AcceptHeader = None) -> Any:
    """Provenance trace: supporting observations and agents, visibility per agent, scores."""
    if (full := _shadowed(service, scene_id, f"hypotheses/{hyp_id}")) is not None:
        return get_scene(full, service, accept)
    return service.trace(scene_id, hyp_id)


@router.get("/kg/{scene_id:path}", response_class=Response,
            responses={200: {"content": _GRAPH_CONTENT}})
def get_scene(scene_id: str, service: ServiceDep, accept: AcceptHeader = None) -> Response:
    """The scene's named graph as Turtle, TriG, N-Triples, N-Quads or JSON-LD (by Accept)."""
    fmt = require(accept, GRAPH_MEDIA)
    media = next(m for m, f in GRAPH_MEDIA.items() if f == fmt)
    return Response(service.graph(scene_id, fmt), media_type=media)


@router.delete("/kg/{scene_id:path}", status_code=204, response_class=Response)
def delete_scene(scene_id: str, service: ServiceDep) -> Response:
    service.delete(scene_id)
    return Response(status_code=204)
