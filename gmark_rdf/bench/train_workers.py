"""Forked workers that each own one contiguous part of the training groups for a whole run.

    with PartWorkers(fit_groups, held_groups, workers) as parts:
        results = parts.map(fn, *args)   # fn(fit_part, held_part, *args) in every part, in order

Building a group's views (its scene's KG for each question, ``Group.view``) is most of the cost
of the training rows. A worker keeps the views of its part in its own memory from one call to
the next — the row-building phases of a method and both semantics — so each view is built once
per method instead of once per phase and semantics (a pool whose tasks land on any process, as
before, rebuilt them every time). ``clear_views`` drops them between methods. Parts are
contiguous and results come back in part order, so concatenating them equals one serial pass,
whatever the number of workers; with one worker (or one part) ``fn`` runs in this process.
"""

from __future__ import annotations

import traceback
from collections.abc import Callable, Sequence
from typing import Any

from gmark_rdf.bench.train_data import Group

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


def _serve(conn: Any, part: Part) -> None:
    """A worker's loop: run each (fn, args) received on its part, send (ok, value) back."""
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
                proc = ctx.Process(target=_serve, args=(theirs, part), daemon=True)
                proc.start()
                theirs.close()
                self._procs.append(proc)
                self._conns.append(mine)

    def map(self, fn: Callable[..., Any], *args: Any) -> list[Any]:
        """``fn(fit_part, held_part, *args)`` of every part, in part order; a worker's exception
        is raised here (the first in part order)."""
        if not self._procs:
            return [fn(*part, *args) for part in self._parts]
        for conn in self._conns:
            conn.send((fn, args))
        replies = [conn.recv() for conn in self._conns]
        for ok, value in replies:
            if not ok:
                raise value
        return [value for _, value in replies]

    def clear_views(self) -> None:
        """Drop every group's views (a method's views are not another method's)."""
        self.map(_clear)

    def close(self) -> None:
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

    def __exit__(self, *exc: object) -> None:
        self.close()
