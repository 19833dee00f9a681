"""Faults: SIGKILL in the middle of ingest (embedded store) and a remote store outage."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import pyoxigraph as ox
import pytest
from fastapi.testclient import TestClient

from gmark_rdf.pipeline import build_scene_graph
from gmark_rdf.service import Settings, create_app

from .conftest import OxigraphServer, alive, free_port, needs_oxigraph, wait_http
from .scenes import make_scene


def _serve(data: Path, port: int, durability: str = "flush",
           engine: str = "auto") -> subprocess.Popen[bytes]:
    env = {**os.environ, "GMARK_DURABILITY": durability, "GMARK_STORE_ENGINE": engine}
    env.pop("GMARK_INGEST_PROCESSES", None)  # the default: an ingest worker process per spare CPU
    proc = subprocess.Popen(
        [sys.executable, "-m", "gmark_rdf.cli.main", "serve", "--data", str(data),
         "--port", str(port)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    wait_http(f"http://127.0.0.1:{port}/healthz", timeout_s=60, proc=proc)
    return proc


def _children(pid: int) -> list[int]:
    """Live child processes of ``pid`` (Linux /proc)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            if stat.read_text().rsplit(")", 1)[1].split()[1] == str(pid):
                out.append(int(stat.parent.name))
        except (OSError, IndexError):
            continue
    return out


def _count(base: str, sid: str) -> int:
    r = httpx.get(f"{base}/kg/{sid}", headers={"Accept": "application/n-triples"}, trust_env=False)
    assert r.status_code == 200, (sid, r.status_code)
    return len(list(ox.parse(r.content, format=ox.RdfFormat.N_TRIPLES)))


@pytest.mark.integration
@pytest.mark.parametrize(("engine", "durability"),
                         [("journal", "flush"), ("journal", "wal"), ("rocksdb", "flush")])
def test_sigkill_during_ingest_keeps_every_acknowledged_scene(tmp_path: Path, engine: str,
                                                              durability: str) -> None:
    data, port = tmp_path / "store", free_port()
    base = f"http://127.0.0.1:{port}"
    scenes = {f"kill/{i}": make_scene(f"kill/{i}", objects=1 + i % 17, seed=i) for i in range(400)}
    expected = {sid: build_scene_graph(raw).counts()["triples"] for sid, raw in scenes.items()}
    acked: dict[str, int] = {}
    enough = threading.Event()

    def ingest(ids: list[str]) -> None:
        with httpx.Client(base_url=base, trust_env=False, timeout=10) as c:
            for sid in ids:
                try:
                    r = c.post("/kg?validate=false", json=scenes[sid])
                except httpx.TransportError:
                    return
                if r.status_code == 201:
                    acked[sid] = r.json()["counts"]["triples"]
                if len(acked) >= 40:
                    enough.set()

    proc = _serve(data, port, durability, engine)
    ids = sorted(scenes)
    threads = [threading.Thread(target=ingest, args=(ids[k::2],)) for k in range(2)]
    for t in threads:
        t.start()
    assert enough.wait(timeout=120), "the server acknowledged too few scenes"
    workers = _children(proc.pid)  # the ingest worker (one per spare CPU) and its helpers
    assert workers or (os.cpu_count() or 1) < 2
    os.kill(proc.pid, signal.SIGKILL)  # in the middle of ingest: both clients are still posting
    proc.wait()
    deadline = time.monotonic() + 15
    while any(alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [w for w in workers if alive(w)], "ingest workers outlived the killed server"
    for t in threads:
        t.join(timeout=30)
    assert len(acked) < len(scenes), "the kill came after the whole ingest; nothing was tested"

    proc = _serve(data, port)  # auto: opens what the folder holds
    try:
        stored = httpx.get(base + "/kg", params={"limit": 1000}, trust_env=False).json()["scenes"]
        assert set(acked) <= set(stored)
        for sid in acked:
            assert _count(base, sid) == acked[sid] == expected[sid]
        for sid in set(stored) - set(acked):  # in flight at the kill: whole, never half
            assert _count(base, sid) == expected[sid]
    finally:
        os.kill(proc.pid, signal.SIGTERM)
        proc.wait(timeout=20)


@pytest.mark.integration
@needs_oxigraph
def test_remote_outage_is_503_and_loses_nothing(tmp_path: Path) -> None:
    server = OxigraphServer(tmp_path / "ox")
    server.start()
    try:
        app = create_app(Settings(store_url=server.url, store_timeout_s=2, retry_after_s=7))
        with TestClient(app) as c:
            first = [make_scene(f"out/{i}", objects=2 + i) for i in range(3)]
            for raw in first:
                assert c.post("/kg", json=raw).status_code == 201
            server.stop()
            r = c.post("/kg", json=make_scene("out/late", objects=3))
            assert r.status_code == 503
            assert r.headers["retry-after"] == "7"
            assert r.headers["content-type"].startswith("application/problem+json")
            assert r.json()["type"].endswith("/store-unavailable")
            assert c.get("/healthz").status_code == 503
            assert c.get("/kg/out/0").status_code == 503
            assert c.get("/sparql", params={"query": "ASK {}"}).status_code == 503
            server.start()  # same folder, same port
            assert c.post("/kg", json=make_scene("out/late", objects=3)).status_code == 201
            assert c.get("/kg").json()["scenes"] == ["out/0", "out/1", "out/2", "out/late"]
            for raw in first:
                r = c.get(f"/kg/{raw['scene_id']}", headers={"Accept": "application/n-triples"})
                got = len(list(ox.parse(r.content, format=ox.RdfFormat.N_TRIPLES)))
                assert got == build_scene_graph(raw).counts()["triples"]
    finally:
        server.stop()
