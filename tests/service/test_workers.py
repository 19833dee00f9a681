"""Ingest worker processes over pipes: results, errors, queueing, a dying worker, shutdown."""

from __future__ import annotations

import asyncio
import os
import signal
import time

import pytest

from gmark_rdf.errors import SceneError, StoreUnavailableError
from gmark_rdf.service.operations import prepare_scene
from gmark_rdf.service.workers import IngestWorkers

from .conftest import alive
from .scenes import make_scene


def slow_square(x: int, delay: float = 0.0) -> int:
    time.sleep(delay)
    return x * x


@pytest.mark.parametrize("loop", ["asyncio", "uvloop"])
def test_results_errors_and_queueing(loop: str) -> None:
    """Under uvicorn's loop too: uvloop makes a watched fd non-blocking, which once broke
    reading a result larger than one pipe read."""
    workers = IngestWorkers(2)

    async def main() -> None:
        got = await asyncio.gather(*(workers.run(slow_square, k, 0.01) for k in range(20)))
        assert got == [k * k for k in range(20)]
        big = await asyncio.gather(*(workers.run(big_text, k) for k in range(8)))
        assert [len(t) for t in big] == [300_000 + k for k in range(8)]
        prepared = await workers.run(prepare_scene, make_scene("w", objects=3), True, "core",
                                     "auto")
        assert prepared.scene_id == "w" and prepared.report["conforms"]
        bad = make_scene("w2")
        bad["agents"][1]["role"] = "ego"
        with pytest.raises(SceneError) as err:
            await workers.run(prepare_scene, bad, False, "core", "auto")
        assert err.value.problems  # the problem list crossed the pipe

    try:
        if loop == "uvloop":
            uvloop = pytest.importorskip("uvloop")
            uvloop.run(main())
        else:
            asyncio.run(main())
    finally:
        workers.close()
    assert all(not alive(pid) for pid in workers.pids)


def big_text(k: int) -> str:
    return "x" * (300_000 + k)


def test_a_dying_worker_fails_its_call_and_is_replaced() -> None:
    workers = IngestWorkers(1)
    (victim,) = workers.pids

    async def main() -> None:
        call = asyncio.ensure_future(workers.run(slow_square, 3, 5.0))
        await asyncio.sleep(0.5)
        os.kill(victim, signal.SIGKILL)
        with pytest.raises(StoreUnavailableError, match="died"):
            await call
        assert await workers.run(slow_square, 4) == 16  # served by the replacement

    try:
        asyncio.run(main())
        assert workers.pids and workers.pids != [victim]
    finally:
        workers.close()
