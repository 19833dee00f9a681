"""gmark_rdf.bench.train_workers: parts in order, state kept per worker, errors raised here."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import pytest

from gmark_rdf.bench.train_workers import PartWorkers, split_parts
from gmark_rdf.errors import InputError


@dataclass
class _G:  # what the workers need of a Group: its views
    n: int
    views: dict[str, Any] = field(default_factory=dict)


def _build(fit: list[_G], held: list[_G], tag: str) -> tuple[list[int], list[int], int]:
    """Builds a 'view' per group; returns how many this process had already built (kept)."""
    kept = sum(tag in g.views for g in (*fit, *held))
    for g in (*fit, *held):
        g.views.setdefault(tag, g.n * 10)
    return [g.views[tag] for g in fit], [g.views[tag] for g in held], kept


def _fail(fit: list[_G], held: list[_G]) -> None:
    if any(g.n == 7 for g in (*fit, *held)):
        raise InputError("group 7 is bad")


def test_split_parts_keeps_the_order_and_each_groups_split() -> None:
    fit, held = [_G(i) for i in range(5)], [_G(i) for i in range(5, 8)]
    parts = split_parts(fit, held, 3)  # type: ignore[arg-type]
    assert [[g.n for g in f] + [g.n for g in h] for f, h in parts] == [[0, 1, 2], [3, 4, 5], [6, 7]]
    assert [len(h) for _, h in parts] == [0, 1, 2]


@pytest.mark.parametrize("workers", [1, 2, 3])
def test_results_in_part_order_and_views_kept_between_calls(workers: int) -> None:
    fit, held = [_G(i) for i in range(6)], [_G(i) for i in range(6, 9)]
    with PartWorkers(fit, held, workers) as parts:  # type: ignore[arg-type]
        first = parts.map(_build, "a")
        assert [v for f, _, _ in first for v in f] == [i * 10 for i in range(6)]
        assert [v for _, h, _ in first for v in h] == [i * 10 for i in range(6, 9)]
        assert sum(k for *_, k in first) == 0
        assert sum(k for *_, k in parts.map(_build, "a")) == 9  # built once, kept in the worker
        parts.clear_views()
        assert sum(k for *_, k in parts.map(_build, "a")) == 0


@pytest.mark.parametrize("workers", [1, 2])
def test_a_workers_error_is_raised_in_the_caller(workers: int) -> None:
    fit, held = [_G(i) for i in range(6)], [_G(i) for i in range(6, 9)]
    with PartWorkers(fit, held, workers) as parts:  # type: ignore[arg-type]
        with pytest.raises(InputError, match="group 7 is bad"):
            parts.map(_fail)
        assert len(parts.map(_build, "b")) == workers  # the workers still serve


def _die(fit: list[_G], held: list[_G]) -> None:
    import os
    import signal

    if any(g.n == 7 for g in (*fit, *held)):
        os.kill(os.getpid(), signal.SIGKILL)  # as the OOM killer would


def test_a_worker_that_dies_is_an_error_naming_it_not_a_hang() -> None:
    from gmark_rdf.errors import GmarkError

    fit, held = [_G(i) for i in range(6)], [_G(i) for i in range(6, 9)]
    with PartWorkers(fit, held, 3) as parts:  # type: ignore[arg-type]
        with pytest.raises(GmarkError, match=r"worker 3 of 3 .* died \(exit code -9"):
            parts.map(_die)
        with pytest.raises(GmarkError, match="worker 3 of 3"):  # and stays an error, no hang
            parts.map(_build, "c")


def _self_kill() -> None:
    import os
    import signal

    os.kill(os.getpid(), signal.SIGKILL)


def _threads() -> int:
    from threadpoolctl import threadpool_info

    return max(i["num_threads"] for i in threadpool_info())


def test_forked_fits_run_in_order_single_threaded_and_a_dead_one_is_an_error() -> None:
    from functools import partial

    from gmark_rdf.bench.train_workers import run_forked
    from gmark_rdf.errors import GmarkError

    assert run_forked([partial(pow, 2, k) for k in range(5)], 2) == [1, 2, 4, 8, 16]
    assert run_forked([_threads, _threads], 2) == [1, 1]  # OpenMP's pool too, not only numpy's
    with pytest.raises(GmarkError, match="died"):
        run_forked([_threads, _self_kill], 2)


def test_workers_die_with_their_parent(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """The parent killed (SIGKILL: no clean-up runs) leaves no worker behind."""
    import os
    import signal
    import subprocess
    import sys
    import time

    script = (
        "import sys, time\n"
        "from gmark_rdf.bench.train_workers import PartWorkers\n"
        "from tests.bench.test_train_workers import _G\n"
        "parts = PartWorkers([_G(i) for i in range(4)], [], 2)\n"
        "print(' '.join(str(p.pid) for p in parts._procs), flush=True)\n"
        "time.sleep(60)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True,
                            cwd=os.path.dirname(os.path.dirname(os.path.dirname(__file__))))
    assert proc.stdout is not None
    pids = [int(p) for p in proc.stdout.readline().split()]
    assert len(pids) == 2
    proc.send_signal(signal.SIGKILL)
    proc.wait()

    def alive(pid: int) -> bool:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        with open(f"/proc/{pid}/stat") as f:  # a zombie (not yet reaped by init) is gone
            return f.read().split(")")[-1].split()[0] != "Z"

    deadline = time.monotonic() + 10
    while any(alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(alive(p) for p in pids)
