"""Response models (for the OpenAPI document) and shared OpenAPI fragments."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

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
    heads: str | None = Field(None, description="the heads that answered (learned or rules, "
                                                "as GET's default); null: no answers asked")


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


class AnswerObjectOut(_Open):
    """One object of an answer (``heads.retrieval.AnswerObject``, ``heads.answers``)."""

    model_config = ConfigDict(extra="allow", populate_by_name=True)
    iri: str | None = Field(description="the hypothesis (kind agent: the CAV); null for a "
                                        "location no object matches")
    kind: Literal["hypothesis", "agent", "location"]
    x_m: float
    y_m: float
    class_: str = Field(alias="class")
    visibility: str | None = Field(description="vis(h, asker) of a hypothesis")
    supporting_agents: list[str]
    supporting_observations: list[str]
    located_at_agent: str | None = Field(description="the CAV whose location x_m, y_m are")
    future: list[float] | None = Field(None, description="q5/q6/q7: [x, y] at 3 s (ego frame, "
                                                         "metres, 0.1 m as the answer says)")
    action: str | None = Field(None, description="q5/q6/q7: moving forward, turning left, "
                                                 "turning right or staying at the same location")
    action_index: int | None = None


class ClassOut(BaseModel):
    name: str
    index: int


class AnswerOut(_Open):
    task: str
    scene_id: str
    asker: str
    semantics: str  # "corrected" (what the asker should be told) or "official" (the labels')
    heads: str  # "rules" or "learned"
    trust: bool = Field(True, description="the heads used the KG's trust: the rule heads left out "
                        "hypotheses that conflict with the ego's free space, the learned ones got "
                        "the trust features")
    answer: str
    objects: list[AnswerObjectOut]
    other_cav: str | None = Field(None, description="q6: the CAV asked about (null: none)")
    notable: bool | None = Field(None, description="q6: whether it is notable to the asker")
    future: list[float] | None = Field(None, description="q6: its 3 s planned position")
    action: str | None = Field(None, description="q6: its action")
    action_index: int | None = None
    speed: ClassOut | None = Field(None, description="q8: fast, moderate, slow, very slow, stop")
    steering: ClassOut | None = Field(None, description="q8: left, slightly left, straight, "
                                                        "slightly right, right")
    waypoints: list[list[float]] | None = Field(None, description="q9: six [x, y] at 0.5 … "
                                                                  "3.0 s, ego frame, metres")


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
    """``POST /kg``'s body: a scene JSON, or a set of V2X evidence messages."""
    from gmark_rdf.comm.envelope import MEDIA_TYPE, message_set_json_schema

    schema = dict(scene_json_schema())
    schema.pop("$schema", None)
    return {"required": True, "content": {"application/json": {"schema": schema},
                                          MEDIA_TYPE: {"schema": message_set_json_schema()}}}
