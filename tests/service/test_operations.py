"""Service internals that the HTTP tests cannot pin down: group commit and the settings."""

from __future__ import annotations

import os
import threading
import time
from typing import Any

import pytest
from fastapi.testclient import TestClient

from gmark_rdf.pipeline import build_scene_graph
from gmark_rdf.rdf.shacl import available_engines, resolve_engine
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


def test_ingest_in_a_process_pool() -> None:
    """Scenes built and validated in a worker process: same answers, same errors."""
    with TestClient(create_app(Settings(memory=True, ingest_processes=1))) as c:
        raw = make_scene("pool", objects=4)
        r = c.post("/kg?answers=q4", json=raw)
        assert r.status_code == 201
        body = r.json()
        assert body["validation"] == {"conforms": True, "level": "core", "violation_count": 0,
                                      "engine": resolve_engine("auto")}
        assert body["counts"] == build_scene_graph(raw).counts()
        assert body["answers"][0]["task"] == "q4"
        assert c.post("/kg?validate=false", json=make_scene("pool1")).status_code == 201
        bad: dict[str, Any] = make_scene("pool2")
        bad["agents"][1]["role"] = "ego"
        r = c.post("/kg", json=bad)
        assert r.status_code == 422 and r.json()["problems"]  # the problem list came back
        assert c.post("/kg?asker=nobody", json=make_scene("pool3")).status_code == 400
        assert c.get("/kg").json()["scenes"] == ["pool", "pool1"]


def test_ingest_processes_auto() -> None:
    assert Settings(ingest_processes=0).ingest_workers == 0
    assert Settings(ingest_processes=3).ingest_workers == 3
    auto = Settings(ingest_processes=None).ingest_workers
    assert auto == min(4, max(0, (os.cpu_count() or 1) - 1))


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


def test_ingest_engine_setting_default_env_and_response(monkeypatch: pytest.MonkeyPatch) -> None:
    assert Settings().validation_engine == "auto"
    monkeypatch.setenv("GMARK_VALIDATION_ENGINE", "pyshacl")
    assert Settings().validation_engine == "pyshacl"
    monkeypatch.setenv("GMARK_VALIDATION_ENGINE", "no-such-engine")
    with pytest.raises(ValueError, match="validation_engine"):
        Settings()
    monkeypatch.delenv("GMARK_VALIDATION_ENGINE")
    for engine in ("auto", "pyshacl"):
        with TestClient(create_app(Settings(memory=True, validation_engine=engine))) as c:
            r = c.post("/kg", json=make_scene(f"engine/{engine}", objects=4))
            assert r.status_code == 201, r.text
            assert r.json()["validation"]["engine"] == resolve_engine(engine)
            assert r.json()["timings_ms"]["validate_ms"] > 0


@pytest.mark.parametrize("engine", available_engines())
def test_ingest_rejects_a_broken_graph_with_every_engine(engine: str,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    """The graph (not the JSON) breaks a shape: the ingest's engine must catch it, store
    nothing, and report the same violations as pyshacl."""
    import dataclasses

    from gmark_rdf.pipeline import build_scene_graph
    from gmark_rdf.rdf.materialize import SceneText
    from gmark_rdf.rdf.shacl import validate_quads
    from gmark_rdf.rdf.store import OxigraphStore
    from gmark_rdf.service import operations
    from gmark_rdf.service.operations import IngestOptions, SceneService, ValidationFailedError

    attributed = "http://www.w3.org/ns/prov#wasAttributedTo"

    def broken_build(raw: Any) -> Any:
        sg = build_scene_graph(raw)
        kept = [q for q in sg.quads if q.predicate.value != attributed]
        return dataclasses.replace(sg, text=SceneText.from_quads(kept))

    monkeypatch.setattr(operations, "build_scene_graph", broken_build)
    service = SceneService(OxigraphStore(), validation_engine=engine)  # type: ignore[arg-type]
    with pytest.raises(ValidationFailedError) as err:
        service.ingest(make_scene("broken", objects=3), IngestOptions())
    reference = validate_quads(broken_build(make_scene("broken", objects=3)).quads)
    got = err.value.report["violations"]
    assert len(got) == len(reference.violations) > 0
    assert sorted(v["focus"] for v in got) == sorted(v.focus for v in reference.violations)
    simple = "http://www.w3.org/ns/prov#wasAttributedTo"  # the detections' own shape
    assert {v["focus"] for v in got if v["path"] == simple} == {
        v.focus for v in reference.violations if v.path == simple} != set()
    assert service.store.scene_ids() == [] and service.ingest_counts["invalid"] == 1


def test_a_busy_query_pool_queues_briefly_then_answers_503() -> None:
    """Every worker taken: a query waits ``queue_s`` for one; freed in time it runs, else 503."""
    import asyncio

    import pyoxigraph as ox

    from gmark_rdf.errors import StoreUnavailableError
    from gmark_rdf.rdf.store import OxigraphStore
    from gmark_rdf.service.userquery import QueryRunner

    async def ask(runner: QueryRunner) -> bytes:
        out = await runner.query("ASK {}", "json", ox.RdfFormat.N_TRIPLES)
        return out.body

    runner = QueryRunner(OxigraphStore(), timeout_s=5, max_rows=10, workers=1, queue_s=0.0)
    runner._slots.acquire()  # the only worker is busy
    with pytest.raises(StoreUnavailableError):
        asyncio.run(ask(runner))
    runner = QueryRunner(OxigraphStore(), timeout_s=5, max_rows=10, workers=1, queue_s=30.0)
    runner._slots.acquire()
    threading.Timer(0.05, runner._slots.release).start()  # freed while the query waits
    assert b"true" in asyncio.run(ask(runner))
    runner = QueryRunner(OxigraphStore(), timeout_s=5, max_rows=10, workers=1, queue_s=0.05)
    runner._slots.acquire()  # never freed: the wait is bounded
    with pytest.raises(StoreUnavailableError):
        asyncio.run(ask(runner))
