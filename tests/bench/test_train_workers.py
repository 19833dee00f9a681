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
