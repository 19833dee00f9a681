"""Response models (for the OpenAPI document) and shared OpenAPI fragments."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict

from gmark_rdf.scene import scene_json_schema


class _Open(BaseModel):
    model_config = ConfigDict(extra="allow")


class IngestOut(_Open):
    scene_id: str
    graph: str
    replaced: bool
    counts: dict[str, int]
    timings_ms: dict[str, float]
    validation: dict[str, Any] | None
    answers: list[dict[str, Any]]


class SceneListOut(_Open):
    total: int
    offset: int
    limit: int
    scenes: list[str]


class ValidationOut(_Open):
    conforms: bool
    level: str
    violation_count: int
    violations: list[dict[str, Any]]


class AnswerOut(_Open):
    task: str
    scene_id: str
    asker: str
    semantics: str  # "corrected" (what the asker should be told) or "official" (the labels')
    answer: str
    objects: list[dict[str, Any]]


class TraceOut(_Open):
    scene_id: str
    hypothesis: str
    id: str
    supporting_agents: list[str]
    observations: list[dict[str, Any]]
    visibility: dict[str, dict[str, Any]]
    confidence: float | None
    uncertainty: float | None
    disagreement: float | None
    relations: list[dict[str, str]]
    properties: dict[str, Any]


class OverviewOut(_Open):
    scene_id: str
    graph: str
    timestamp_s: float
    ego: str | None
    relation_kinds: dict[str, list[str]]
    agents: list[dict[str, Any]]
    hypotheses: list[dict[str, Any]]


class HealthOut(_Open):
    status: str
    backend: str


_PROBLEM_SCHEMA = {"type": "object", "properties": {
    "type": {"type": "string"}, "title": {"type": "string"}, "status": {"type": "integer"},
    "detail": {"type": "string"}, "problems": {"type": "array", "items": {"type": "object"}}},
    "required": ["type", "title", "status", "detail"]}
PROBLEM_RESPONSES: dict[int | str, dict[str, Any]] = {
    code: {"description": desc,
           "content": {"application/problem+json": {"schema": _PROBLEM_SCHEMA}}}
    for code, desc in ((400, "bad input"), (404, "not found"), (406, "not acceptable"),
                       (413, "body too large"), (422, "invalid scene / request / query limit"),
                       (503, "store unavailable; retry after Retry-After seconds"))}


def scene_body_schema() -> dict[str, Any]:
    schema = dict(scene_json_schema())
    schema.pop("$schema", None)
    return {"required": True, "content": {"application/json": {"schema": schema}}}
