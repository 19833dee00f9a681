"""Operations: ``/healthz``, ``/metrics``, ``/schema/scene``."""

from __future__ import annotations

import math
from typing import Any

from fastapi import APIRouter
from fastapi.responses import PlainTextResponse

from gmark_rdf.errors import StoreUnavailableError
from gmark_rdf.scene import scene_json_schema
from gmark_rdf.service.deps import MetricsDep, RunnerDep, ServiceDep, SettingsDep
from gmark_rdf.service.schemas import PROBLEM_RESPONSES, HealthOut

router = APIRouter(tags=["ops"])


@router.get("/healthz", response_model=HealthOut, responses={503: PROBLEM_RESPONSES[503]})
def healthz(service: ServiceDep, settings: SettingsDep) -> dict[str, Any]:
    """200 when the store answers; 503 + Retry-After when it does not."""
    service.ping()
    return {"status": "ok", "backend": settings.backend}


@router.get("/metrics", response_class=PlainTextResponse)
def metrics(metrics: MetricsDep, service: ServiceDep, runner: RunnerDep) -> PlainTextResponse:
    """Prometheus text exposition."""
    try:
        scenes = float(len(service.store.scene_ids()))
    except StoreUnavailableError:
        scenes = math.nan
    text = metrics.render(
        {"gmark_scenes_stored": ("Scenes in the store.", scenes),
         "gmark_sparql_cut_off_total": ("User queries cut off by a limit.", runner.cut_off),
         "gmark_store_flushes_total": ("Group-commit flushes of the on-disk store.",
                                       float(service.flushes))},
        {"gmark_ingest_total": ("POST /kg outcomes.", dict(service.ingest_counts))})
    return PlainTextResponse(text, media_type="text/plain; version=0.0.4")


@router.get("/schema/scene")
def scene_schema() -> dict[str, Any]:
    """JSON Schema of scene JSON version 1 (the body of ``POST /kg``)."""
    return scene_json_schema()
