"""``/view``: the stored scenes (HTML or JSON) and the bird's-eye viewer of one scene."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query
from fastapi.responses import HTMLResponse, JSONResponse, Response

from gmark_rdf.service import pages
from gmark_rdf.service.deps import AcceptHeader, ServiceDep, SettingsDep
from gmark_rdf.service.negotiation import require
from gmark_rdf.service.overview import recent_scenes
from gmark_rdf.service.routes_kg import scene_path
from gmark_rdf.service.schemas import PROBLEM_RESPONSES

router = APIRouter(tags=["view"], responses=PROBLEM_RESPONSES)
_PAGE_MEDIA = {"text/html": "html", "application/json": "json"}


def view_path(scene_id: str) -> str:
    return "/view" + scene_path(scene_id)[len("/kg"):]


@router.get("/view", response_class=HTMLResponse, responses={200: {"content": {
    "application/json": {"schema": {"type": "object"}}}}})
def list_view(service: ServiceDep, settings: SettingsDep, accept: AcceptHeader = None,
              offset: Annotated[int, Query(ge=0)] = 0,
              limit: Annotated[int, Query(ge=1, le=1000)] = 50) -> Response:
    """The stored scenes, newest first by the scene's timestamp, with links to the viewer
    (HTML), or the same page as JSON (``Accept: application/json``)."""
    fmt = require(accept, _PAGE_MEDIA)
    listing: dict[str, Any] = recent_scenes(service.store, offset, min(limit, settings.max_page))
    if fmt == "json":
        return JSONResponse(listing)
    return pages.scene_list_page(listing, view_path)


@router.get("/view/{scene_id:path}", response_class=HTMLResponse)
def scene_view(scene_id: str, service: ServiceDep) -> Response:
    """The bird's-eye viewer of one stored scene: CAVs, plans, hypotheses by provenance,
    answers highlighted, provenance traces (its script reads ``/kg/{id}/overview`` & co.)."""
    if not service.store.has_scene(scene_id):
        return pages.not_found_page(f"No scene {scene_id!r} in the store.")
    return pages.viewer_page(scene_id, scene_path(scene_id))
