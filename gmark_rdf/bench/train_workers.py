"""Forked workers that each own one contiguous part of the training groups for a whole run.

    with PartWorkers(fit_groups, held_groups, workers) as parts:
        results = parts.map(fn, *args)   # fn(fit_part, held_part, *args) in every part, in order
    run_forked(jobs, workers)            # independent zero-argument jobs (the fits), in order

Building a group's views (its scene's KG for each question, ``Group.view``) is most of the cost
of the training rows. A worker keeps the views of its part in its own memory from one call to
the next — the row-building phases of a method and both semantics — so each view is built once
per method instead of once per phase and semantics (a pool whose tasks land on any process, as
before, rebuilt them every time). ``clear_views`` drops them between methods. Parts are
contiguous and results come back in part order, so concatenating them equals one serial pass,
whatever the number of workers; with one worker (or one part) ``fn`` runs in this process.

Every forked child dies with this process (Linux's parent-death signal; a child whose parent is
already gone exits), leaves Ctrl-C to it, and runs numpy / scikit-learn with one thread (the
limit is set after scikit-learn's OpenMP library is loaded — before, it limits nothing). A
child that dies (killed, out of memory) is an error naming it, never a hang.
"""

from __future__ import annotations

import os
import signal
import traceback
from collections.abc import Callable, Sequence
from typing import Any

from gmark_rdf.bench.train_data import Group
from gmark_rdf.errors import GmarkError

Part = tuple[list[Group], list[Group]]  # (groups that fit, groups that choose thresholds)


def split_parts(fit: Sequence[Group], held: Sequence[Group], parts: int) -> list[Part]:
    """``parts`` contiguous slices of fit + held (each slice keeps its groups' split)."""
    n, split = len(fit) + len(held), len(fit)
    size = -(-n // max(1, parts)) if n else 0
    out: list[Part] = []
    for lo in range(0, n, size or 1):
        idx = range(lo, min(n, lo + size))
        out.append(
            ([fit[i] for i in idx if i < split], [held[i - split] for i in idx if i >= split])
        )
    return out


def _clear(fit: list[Group], held: list[Group]) -> None:
    for g in (*fit, *held):
        g.views.clear()


def single_threaded() -> Any:
    """Limit numpy's and scikit-learn's thread pools to one thread (after loading the latter's
    OpenMP library, or the limit does not reach it); returns the limiter (a context manager)."""
    import sklearn.ensemble  # noqa: F401 — loads the OpenMP runtime the limit must reach
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1)


def _child_setup(parent: int) -> None:
    """In a forked child: die with ``parent``, ignore Ctrl-C (the parent handles it), one
    thread."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except (OSError, AttributeError):  # not Linux: the closed pipes still end the workers
        pass
    if os.getppid() != parent:  # the parent died before the signal was armed
        os._exit(1)
    single_threaded()


_PR_SET_PDEATHSIG = 1


def _serve(conn: Any, part: Part, parent: int, inherited: list[Any]) -> None:
    """A worker's loop: run each (fn, args) received on its part, send (ok, value) back."""
    for other in inherited:  # earlier workers' parent ends: only the parent may hold them
        other.close()
    _child_setup(parent)
    while True:
        msg = conn.recv()
        if msg is None:
            break
        fn, args = msg
        try:
            conn.send((True, fn(*part, *args)))
        except BaseException as exc:  # the parent raises it
            try:
                conn.send((False, exc))
            except Exception:  # one that does not pickle
                conn.send((False, RuntimeError(traceback.format_exc())))
    conn.close()


class PartWorkers:
    """One forked process per part (``workers`` parts), alive until ``close``."""

    def __init__(self, fit: Sequence[Group], held: Sequence[Group], workers: int) -> None:
        self._parts = split_parts(fit, held, max(1, workers))
        self._procs: list[Any] = []
        self._conns: list[Any] = []
        if workers > 1 and len(self._parts) > 1:
            import multiprocessing

            ctx = multiprocessing.get_context("fork")
            for part in self._parts:
                mine, theirs = ctx.Pipe()
                proc = ctx.Process(
                    target=_serve,
                    args=(theirs, part, os.getpid(), list(self._conns)),
                    daemon=True,
                )
                proc.start()
                theirs.close()
                self._procs.append(proc)
                self._conns.append(mine)

    def map(self, fn: Callable[..., Any], *args: Any) -> list[Any]:
        """``fn(fit_part, held_part, *args)`` of every part, in part order; a worker's exception
        is raised here (the first in part order)."""
        if not self._procs:
            return [fn(*part, *args) for part in self._parts]
        for k, conn in enumerate(self._conns):
            try:
                conn.send((fn, args))
            except OSError:  # BrokenPipeError: that worker is gone
                raise self._died(k) from None
        replies = []
        for k, conn in enumerate(self._conns):
            try:
                replies.append(conn.recv())
            except (EOFError, OSError):
                raise self._died(k) from None
        for ok, value in replies:
            if not ok:
                raise value
        return [value for _, value in replies]

    def _died(self, k: int) -> GmarkError:
        proc = self._procs[k]
        proc.join(timeout=1)
        return GmarkError(
            f"training worker {k + 1} of {len(self._procs)} (pid {proc.pid}) died (exit code "
            f"{proc.exitcode}: killed, or out of memory?); nothing was written for this method "
            "and semantics"
        )

    def clear_views(self) -> None:
        """Drop every group's views (a method's views are not another method's)."""
        self.map(_clear)

    def close(self, *, kill: bool = False) -> None:
        """Stop the workers: ask them to finish, or (``kill``: after an error) kill them."""
        if kill:
            for proc in self._procs:
                proc.kill()
        for conn in self._conns:
            try:
                conn.send(None)
                conn.close()
            except OSError:
                pass
        for proc in self._procs:
            proc.join(timeout=10)
            if proc.is_alive():
                proc.kill()
        self._procs, self._conns = [], []

    def __enter__(self) -> PartWorkers:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        self.close(kill=exc_type is not None)


def run_forked(jobs: Sequence[Callable[[], Any]], workers: int) -> list[Any]:
    """``job()`` of every job, in order, by up to ``workers`` forked processes (the jobs are
    read from memory the children inherit; only indices and results cross). A child that dies
    is an error naming it, not a hang."""
    if workers <= 1 or len(jobs) <= 1:
        return [job() for job in jobs]
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool

    _JOBS[:] = jobs
    try:
        with ProcessPoolExecutor(
            max_workers=min(workers, len(jobs)),
            mp_context=multiprocessing.get_context("fork"),
            initializer=_child_setup,
            initargs=(os.getpid(),),
        ) as pool:
            return list(pool.map(_run_job, range(len(jobs))))
    except BrokenProcessPool:
        raise GmarkError(
            "a training process fitting the models died (killed, or out of memory?); nothing "
            "was written for this method and semantics"
        ) from None
    finally:
        _JOBS.clear()


_JOBS: list[Callable[[], Any]] = []  # what run_forked's children run (set before they fork)


def _run_job(k: int) -> Any:
    return _JOBS[k]()
