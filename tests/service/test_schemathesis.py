"""Property-based run of the OpenAPI document: no generated request may cause a 5xx."""

from __future__ import annotations

import pytest
import schemathesis
from hypothesis import HealthCheck, settings

from gmark_rdf.service import Settings, create_app

from .conftest import ThreadServer


@schemathesis.serializer("application/sparql-query", "application/sparql-update")
def _sparql_text(_ctx: object, value: object) -> bytes:
    return str(value).encode("utf-8")


schema = schemathesis.openapi.from_dict(create_app(Settings(memory=True)).openapi())


@pytest.mark.slow
@schema.parametrize()
@settings(max_examples=30, deadline=None, suppress_health_check=list(HealthCheck))
def test_no_server_errors(case: schemathesis.Case, live_server: ThreadServer) -> None:
    response = case.call(base_url=live_server.url)
    assert response.status_code < 500, (case.method, case.formatted_path, response.text[:500])
