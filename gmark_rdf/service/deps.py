"""Dependencies of the routes, as ``Annotated`` aliases (the app state is set in the lifespan)."""

from __future__ import annotations

import hmac
from typing import Annotated

from fastapi import Depends, Header, HTTPException, Request

from gmark_rdf.service.metrics import Metrics
from gmark_rdf.service.operations import SceneService
from gmark_rdf.service.settings import Settings
from gmark_rdf.service.userquery import QueryRunner


async def get_settings(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


async def get_service(request: Request) -> SceneService:
    service: SceneService = request.app.state.service
    return service


async def get_runner(request: Request) -> QueryRunner:
    runner: QueryRunner = request.app.state.runner
    return runner


async def get_metrics(request: Request) -> Metrics:
    metrics: Metrics = request.app.state.metrics
    return metrics


SettingsDep = Annotated[Settings, Depends(get_settings)]
ServiceDep = Annotated[SceneService, Depends(get_service)]
RunnerDep = Annotated[QueryRunner, Depends(get_runner)]
MetricsDep = Annotated[Metrics, Depends(get_metrics)]
AcceptHeader = Annotated[str | None, Header(alias="accept")]


def check_update_allowed(settings: Settings, authorization: str | None) -> None:
    """SPARQL Update needs a configured token and ``Authorization: Bearer <token>``."""
    if not settings.update_token:
        raise HTTPException(403, "SPARQL Update is disabled (set GMARK_UPDATE_TOKEN to enable it)")
    scheme, _, token = (authorization or "").partition(" ")
    if scheme.lower() != "bearer" or not hmac.compare_digest(token.strip().encode(),
                                                             settings.update_token.encode()):
        raise HTTPException(401, "SPARQL Update needs Authorization: Bearer <token>",
                            headers={"WWW-Authenticate": 'Bearer realm="gmark sparql update"'})
