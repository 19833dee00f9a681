"""Service fixtures: the same API contract against the in-memory, on-disk and remote backends.

The remote backend is a real ``oxigraph serve`` on 127.0.0.1 (free port, temp dir), started
here and stopped by PID; tests using it are marked ``integration`` and skipped, with the reason,
when the ``oxigraph`` binary is missing.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient

from gmark_rdf.service import Settings, create_app

OXIGRAPH = shutil.which("oxigraph")
needs_oxigraph = pytest.mark.skipif(OXIGRAPH is None,
                                    reason="the `oxigraph` server binary is not installed "
                                           "(pip install oxigraph)")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def alive(pid: int) -> bool:
    """Whether process ``pid`` runs (a zombie does not; Linux /proc)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def wait_http(url: str, timeout_s: float = 20.0,
              proc: subprocess.Popen[bytes] | None = None) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc is not None and proc.poll() is not None:
            raise RuntimeError(f"server exited with {proc.returncode} before answering {url}")
        try:
            httpx.get(url, timeout=1.0, trust_env=False)
            return
        except httpx.TransportError:
            time.sleep(0.05)
    raise RuntimeError(f"nothing answered at {url} within {timeout_s} s")


def stop_process(proc: subprocess.Popen[bytes]) -> None:
    """SIGTERM the process by its PID, SIGKILL it after 10 s, and reap it."""
    if proc.poll() is None:
        os.kill(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait()


class OxigraphServer:
    """``oxigraph serve --location DIR --bind 127.0.0.1:PORT``, stoppable and restartable."""

    def __init__(self, location: Path, port: int | None = None) -> None:
        self.location = location
        self.port = port or free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.proc: subprocess.Popen[bytes] | None = None

    def start(self) -> None:
        assert OXIGRAPH is not None
        self.proc = subprocess.Popen(
            [OXIGRAPH, "serve", "--location", str(self.location), "--bind",
             f"127.0.0.1:{self.port}", "--timeout-s", "5"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        wait_http(self.url + "/query?query=ASK%7B%7D", proc=self.proc)

    def stop(self) -> None:
        if self.proc is not None:
            stop_process(self.proc)
        self.proc = None

    def clear(self) -> None:
        httpx.post(self.url + "/update", content=b"DROP ALL",
                   headers={"Content-Type": "application/sparql-update"}, trust_env=False)


@pytest.fixture(scope="session")
def oxigraph_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[OxigraphServer]:
    if OXIGRAPH is None:
        pytest.skip("the `oxigraph` server binary is not installed (pip install oxigraph)")
    server = OxigraphServer(tmp_path_factory.mktemp("oxigraph"))
    server.start()
    yield server
    server.stop()


def backend_settings(kind: str, request: pytest.FixtureRequest, tmp_path: Path,
                     **overrides: object) -> Settings:
    if kind == "remote":
        server: OxigraphServer = request.getfixturevalue("oxigraph_server")
        server.clear()
        return Settings(store_url=server.url, **overrides)  # type: ignore[arg-type]
    if kind == "disk":
        return Settings(data_dir=tmp_path / "store", **overrides)  # type: ignore[arg-type]
    return Settings(memory=True, **overrides)  # type: ignore[arg-type]


BACKENDS = [
    pytest.param("memory", id="memory"),
    pytest.param("disk", id="disk"),
    pytest.param("remote", id="remote", marks=[pytest.mark.integration, needs_oxigraph]),
]


@pytest.fixture(params=BACKENDS)
def backend(request: pytest.FixtureRequest) -> str:
    return str(request.param)


@pytest.fixture
def make_client(backend: str, request: pytest.FixtureRequest, tmp_path: Path
                ) -> Iterator[object]:
    """``make_client(**settings)`` → a started TestClient on the parametrised backend."""
    clients: list[TestClient] = []

    def make(**overrides: object) -> TestClient:
        c = TestClient(create_app(backend_settings(backend, request, tmp_path, **overrides)))
        c.__enter__()
        clients.append(c)
        return c

    yield make
    for c in clients:
        c.__exit__(None, None, None)


@pytest.fixture
def client(make_client: object) -> TestClient:
    return make_client(update_token="s3cret")  # type: ignore[operator, no-any-return]


class ThreadServer:
    """The app under uvicorn in a thread on 127.0.0.1 (a real socket, for real clients)."""

    def __init__(self, settings: Settings) -> None:
        import threading

        import uvicorn

        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.server = uvicorn.Server(uvicorn.Config(create_app(settings), host="127.0.0.1",
                                                    port=self.port, log_level="warning"))
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    def __enter__(self) -> ThreadServer:
        self.thread.start()
        wait_http(self.url + "/healthz")
        return self

    def __exit__(self, *exc: object) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=10)


@pytest.fixture(scope="module")
def live_server() -> Iterator[ThreadServer]:
    with ThreadServer(Settings(memory=True, update_token="s3cret")) as server:
        yield server
