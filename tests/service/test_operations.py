"""Service internals that the HTTP tests cannot pin down: group commit and the settings."""

from __future__ import annotations

import threading
import time
from typing import Any

import pytest
from fastapi.testclient import TestClient

from gmark_rdf.service import Settings, create_app
from gmark_rdf.service.operations import GroupFlusher

from .scenes import make_scene


def test_group_flush_covers_every_write_before_the_call() -> None:
    writes = 0
    lock = threading.Lock()
    flushed_upto: list[int] = []  # the write counter seen when each flush started

    def flush() -> None:
        with lock:
            flushed_upto.append(writes)
        time.sleep(0.002)

    flusher = GroupFlusher(flush)
    violations: list[tuple[int, int]] = []

    def writer() -> None:
        nonlocal writes
        for _ in range(30):
            with lock:
                writes += 1
                mine = writes
            flusher.wait_durable()
            with lock:
                if not any(seen >= mine for seen in flushed_upto):
                    violations.append((mine, max(flushed_upto, default=-1)))

    threads = [threading.Thread(target=writer) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert violations == []
    assert flusher.flushes == len(flushed_upto)
    assert flusher.flushes < 240, "concurrent callers should share flushes"


def test_group_flush_retries_after_a_failed_flush() -> None:
    calls: list[int] = []

    def flush() -> None:
        calls.append(1)
        if len(calls) == 1:
            raise OSError("disk full")

    flusher = GroupFlusher(flush)
    with pytest.raises(OSError):
        flusher.wait_durable()
    flusher.wait_durable()
    assert len(calls) == 2 and flusher.flushes == 1


def test_settings_from_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GMARK_QUERY_TIMEOUT_S", "2.5")
    monkeypatch.setenv("GMARK_MAX_RESULT_ROWS", "7")
    monkeypatch.setenv("GMARK_STORE_URL", "http://127.0.0.1:7878")
    s = Settings()
    assert (s.query_timeout_s, s.max_result_rows, s.backend) == (2.5, 7, "remote")
    monkeypatch.setenv("GMARK_STORE_URL", "ftp://nope")
    with pytest.raises(ValueError, match="store_url"):
        Settings()


def test_validation_in_a_process_pool() -> None:
    with TestClient(create_app(Settings(memory=True, validation_processes=1))) as c:
        r = c.post("/kg", json=make_scene("pool", objects=4))
        assert r.status_code == 201
        assert r.json()["validation"] == {"conforms": True, "level": "core", "violation_count": 0}
        bad: dict[str, Any] = make_scene("pool2")
        bad["agents"][1]["role"] = "ego"
        assert c.post("/kg", json=bad).status_code == 422


def test_cors_is_off_by_default_and_on_when_configured() -> None:
    headers = {"Origin": "https://ui.example", "Access-Control-Request-Method": "GET"}
    with TestClient(create_app(Settings(memory=True))) as c:
        assert "access-control-allow-origin" not in c.get("/healthz", headers=headers).headers
    with TestClient(create_app(Settings(memory=True, cors_origins=["https://ui.example"]))) as c:
        r = c.get("/healthz", headers=headers)
        assert r.headers["access-control-allow-origin"] == "https://ui.example"


def test_a_non_conforming_report_maps_to_422_with_the_report() -> None:
    import json as _json

    from gmark_rdf.pipeline import build_scene_graph
    from gmark_rdf.rdf.shacl import validate_quads
    from gmark_rdf.service.operations import ValidationFailedError
    from gmark_rdf.service.problems import error_response

    sg = build_scene_graph(make_scene("broken", objects=3))
    attributed = "http://www.w3.org/ns/prov#wasAttributedTo"
    report = validate_quads([q for q in sg.quads if q.predicate.value != attributed]).to_dict()
    assert report["conforms"] is False
    resp = error_response(ValidationFailedError("broken", report), retry_after_s=5)
    body = _json.loads(bytes(resp.body))
    assert resp.status_code == 422 and resp.media_type == "application/problem+json"
    assert body["type"].endswith("/scene-invalid")
    assert body["validation"]["violation_count"] == len(report["violations"]) > 0
    assert len(body["problems"]) == min(50, len(report["violations"]))
