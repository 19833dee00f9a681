"""Ingest worker processes, driven from the event loop over one pipe each (no helper threads).

The server process owns the store and holds the GIL for HTTP and Oxigraph; building and
validating a scene runs here, in parallel. Why not ``concurrent.futures.ProcessPoolExecutor``:
it moves every task through a manager thread and a queue-feeder thread, measured at ~0.57 ms
of the server process's CPU per task (~10% of an ingest) against ~0.14 ms with a pipe read
from the loop (``loop.add_reader``).

A worker exits when its pipe closes, which is also what happens when the server process dies
(even by SIGKILL). A worker that dies while building fails that one request with
:class:`StoreUnavailableError` (503, retry) and is replaced in the background.
"""

from __future__ import annotations

import asyncio
import collections
import multiprocessing
import multiprocessing.connection
import os
import pickle
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from gmark_rdf.errors import StoreUnavailableError

_PICKLE = pickle.HIGHEST_PROTOCOL
_READY = b"ready"


def _worker_main(conn: multiprocessing.connection.Connection,
                 warm_up: Callable[..., None] | None, warm_args: tuple[Any, ...]) -> None:
    if warm_up is not None:
        warm_up(*warm_args)
    conn.send_bytes(_READY)
    while True:
        try:
            message = conn.recv_bytes()
        except (EOFError, OSError):
            return  # the server closed the pipe or is gone
        fn, args = pickle.loads(message)
        try:
            out: tuple[bool, Any] = (True, fn(*args))
        except Exception as exc:  # sent back and raised in the server, request by request
            out = (False, exc)
        try:
            data = pickle.dumps(out, _PICKLE)
        except Exception as exc:  # an unpicklable result or exception
            data = pickle.dumps((False, RuntimeError(f"ingest worker: {exc!r}")), _PICKLE)
        conn.send_bytes(data)


@dataclass(eq=False)
class _Worker:
    process: multiprocessing.process.BaseProcess
    conn: multiprocessing.connection.Connection
    task: asyncio.Future[tuple[bool, Any]] | None = None
    attached: bool = False


class IngestWorkers:
    """``n`` worker processes; :meth:`run` sends one call to an idle one (FIFO when all busy).

    Use from one event loop; start-up (spawn + ``warm_up(*warm_args)`` in each worker) blocks
    until every worker is ready.
    """

    def __init__(self, n: int, warm_up: Callable[..., None] | None = None,
                 warm_args: tuple[Any, ...] = ()) -> None:
        if n < 1:
            raise ValueError("at least one worker")
        self._ctx = multiprocessing.get_context("spawn")
        self._warm = (warm_up, warm_args)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._workers = [self._spawn() for _ in range(n)]
        for w in self._workers:
            self._wait_ready(w)
        self._idle: list[_Worker] = list(self._workers)
        self._waiting: collections.deque[tuple[bytes, asyncio.Future[tuple[bool, Any]]]] = (
            collections.deque())
        self._closed = False

    def _spawn(self) -> _Worker:
        here, there = self._ctx.Pipe()
        process = self._ctx.Process(target=_worker_main, args=(there, *self._warm),
                                    name="gmark-ingest", daemon=True)
        process.start()
        there.close()
        return _Worker(process=process, conn=here)

    @staticmethod
    def _wait_ready(w: _Worker) -> None:
        try:
            ok = w.conn.recv_bytes() == _READY
        except (EOFError, OSError):
            ok = False
        if not ok:
            raise RuntimeError(f"ingest worker {w.process.pid} did not start "
                               f"(exit code {w.process.exitcode})")

    @property
    def pids(self) -> list[int]:
        return [w.process.pid for w in self._workers if w.process.pid is not None]

    # -- running calls
    async def run(self, fn: Callable[..., Any], *args: Any) -> Any:
        """``fn(*args)`` in a worker process; its exception is raised here."""
        if self._closed:
            raise StoreUnavailableError("the ingest workers are shut down")
        loop = asyncio.get_running_loop()
        self._attach(loop)
        future: asyncio.Future[tuple[bool, Any]] = loop.create_future()
        message = pickle.dumps((fn, args), _PICKLE)
        if self._idle:
            self._send(self._idle.pop(), message, future)
        else:
            self._waiting.append((message, future))
        ok, value = await future
        if ok:
            return value
        raise value

    def _attach(self, loop: asyncio.AbstractEventLoop) -> None:
        if self._loop is None:
            self._loop = loop
        elif self._loop is not loop:
            raise RuntimeError("IngestWorkers is bound to another event loop")
        for w in self._workers:
            if not w.attached:
                loop.add_reader(w.conn.fileno(), self._on_readable, w)
                # uvloop makes the fd non-blocking; the reads and writes of whole messages
                # below rely on blocking ones (a 60 KB result arrives in more than one read)
                os.set_blocking(w.conn.fileno(), True)
                w.attached = True

    def _send(self, w: _Worker, message: bytes, future: asyncio.Future[tuple[bool, Any]]
              ) -> None:
        w.task = future
        try:
            w.conn.send_bytes(message)
        except OSError:
            self._lost(w)

    def _on_readable(self, w: _Worker) -> None:
        try:
            data = w.conn.recv_bytes()
        except (EOFError, OSError):
            self._lost(w)
            return
        future, w.task = w.task, None
        if future is not None and not future.done():
            try:
                future.set_result(pickle.loads(data))
            except Exception as exc:  # a result that does not unpickle here
                future.set_result((False, RuntimeError(f"ingest worker result: {exc!r}")))
        self._next(w)

    def _next(self, w: _Worker) -> None:
        while self._waiting:
            message, future = self._waiting.popleft()
            if not future.done():  # skip requests that were cancelled while waiting
                self._send(w, message, future)
                return
        self._idle.append(w)

    def _lost(self, w: _Worker) -> None:
        """A worker died: fail its call, replace it in the background."""
        if self._loop is not None and w.attached:
            self._loop.remove_reader(w.conn.fileno())
        w.conn.close()
        self._workers.remove(w)
        if w in self._idle:
            self._idle.remove(w)
        future, w.task = w.task, None
        if future is not None and not future.done():
            future.set_result((False, StoreUnavailableError(
                "an ingest worker process died while building the scene; retry")))
        if not self._closed and self._loop is not None:
            self._loop.create_task(self._replace())

    async def _replace(self) -> None:
        assert self._loop is not None
        w = await self._loop.run_in_executor(None, self._spawn_ready)
        if self._closed:
            w.conn.close()
            return
        self._workers.append(w)
        self._attach(self._loop)
        self._next(w)

    def _spawn_ready(self) -> _Worker:
        w = self._spawn()
        self._wait_ready(w)
        return w

    def close(self) -> None:
        """Stop every worker (their pipes close; they exit) and fail calls still waiting."""
        self._closed = True
        for w in list(self._workers):
            if self._loop is not None and w.attached and not self._loop.is_closed():
                self._loop.remove_reader(w.conn.fileno())
            w.conn.close()
        for w in self._workers:
            w.process.join(timeout=5)
            if w.process.is_alive():
                w.process.kill()
        pending = [f for _, f in self._waiting] + [w.task for w in self._workers if w.task]
        for future in pending:
            if not future.done():
                future.set_result((False, StoreUnavailableError("the service is shutting down")))
        self._waiting.clear()
