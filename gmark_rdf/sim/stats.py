"""Calibration statistics of a kit (real V2V4Real GT or simulated), computed the same way."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from gmark_rdf.scene.adapters.kit_check import has_known_visibility

FIGURES: tuple[str, ...] = (
    "objects_per_frame_mean",
    "objects_per_frame_median",
    "objects_per_frame_p90",
    "objects_per_frame_max",
    "distance_p10_m",
    "distance_median_m",
    "distance_p90_m",
    "distance_max_m",
    "share_both",
    "share_only_cav1",
    "share_only_ego",
    "share_neither",
    "car_length_p5_m",
    "car_length_median_m",
    "car_length_p95_m",
)


@dataclass(frozen=True, slots=True, kw_only=True)
class KitStats:
    """Figures of BENCHMARK.md §1. Shares use only frames with known visibility."""

    frames: int
    objects: int
    values: tuple[tuple[str, float], ...]

    def as_dict(self) -> dict[str, float]:
        return dict(self.values)


def compute_kit_stats(records: Iterable[dict[str, Any]]) -> KitStats:
    """Objects/frame, distance from ego, CAV_EGO/CAV_1 visibility shares, car length.

    Distances are BEV centre distances in the CAV_EGO LiDAR frame; car lengths use objects of
    class car (every object when the kit has no ``class`` field, as in V2V4Real).
    """
    counts: list[int] = []
    dist: list[float] = []
    car_len: list[float] = []
    share = {"both": 0, "cav1": 0, "ego": 0, "neither": 0}
    for r in records:
        objs = r["objects"]
        counts.append(len(objs))
        dist.extend(float(np.hypot(o["x"], o["y"])) for o in objs)
        car_len.extend(float(o["l"]) for o in objs if (o.get("class") or "car") == "car")
        if not has_known_visibility(r):
            continue
        ego, cav1 = set(r["visible_to"].get("ego", [])), set(r["visible_to"].get("cav1", []))
        for o in objs:
            e, c = o["id"] in ego, o["id"] in cav1
            share["both" if e and c else "cav1" if c else "ego" if e else "neither"] += 1
    if not counts:
        raise ValueError("the kit has no frames")
    n = np.asarray(counts, dtype=np.float64)
    d = np.asarray(dist if dist else [np.nan])
    lengths = np.asarray(car_len if car_len else [np.nan])
    total = max(1, sum(share.values()))
    values = (
        ("objects_per_frame_mean", float(n.mean())),
        ("objects_per_frame_median", float(np.median(n))),
        ("objects_per_frame_p90", float(np.percentile(n, 90))),
        ("objects_per_frame_max", float(n.max())),
        ("distance_p10_m", float(np.percentile(d, 10))),
        ("distance_median_m", float(np.median(d))),
        ("distance_p90_m", float(np.percentile(d, 90))),
        ("distance_max_m", float(np.max(d))),
        ("share_both", share["both"] / total),
        ("share_only_cav1", share["cav1"] / total),
        ("share_only_ego", share["ego"] / total),
        ("share_neither", share["neither"] / total),
        ("car_length_p5_m", float(np.percentile(lengths, 5))),
        ("car_length_median_m", float(np.median(lengths))),
        ("car_length_p95_m", float(np.percentile(lengths, 95))),
    )
    return KitStats(frames=len(counts), objects=int(n.sum()), values=values)


def compute_relative_error(a: KitStats, b: KitStats) -> dict[str, float]:
    """|a - b| / |b| per figure (b = reference); 0 where both are 0, inf where only b is."""
    av, bv = a.as_dict(), b.as_dict()
    return {
        k: abs(av[k] - bv[k]) / abs(bv[k]) if bv[k] else (0.0 if av[k] == 0 else float("inf"))
        for k in FIGURES
    }


def _cell(key: str, stats: KitStats) -> str:
    v = stats.as_dict()[key]
    return f"{100 * v:.1f}%" if key.startswith("share") else f"{v:.2f}"


def format_stats_table(columns: list[tuple[str, KitStats]], tolerance: float = 0.2) -> str:
    """Markdown table of the figures side by side; with >= 2 columns the last column is the
    relative deviation of column 2 from column 1 (the reference) and a pass mark."""
    head = "| figure | " + " | ".join(name for name, _ in columns)
    rule = "|---|" + "---|" * len(columns)
    if len(columns) >= 2:
        head += " | rel. diff |"
        rule += "---|"
        err = compute_relative_error(columns[1][1], columns[0][1])
    else:
        head += " |"
    lines = [head, rule]
    for key in FIGURES:
        cells = [_cell(key, st) for _, st in columns]
        row = f"| {key} | " + " | ".join(cells) + " |"
        if len(columns) >= 2:
            row += f" {100 * err[key]:.1f}% {'ok' if err[key] <= tolerance else 'OFF'} |"
        lines.append(row)
    lines.append(
        "| frames | "
        + " | ".join(str(st.frames) for _, st in columns)
        + (" | |" if len(columns) >= 2 else " |")
    )
    return "\n".join(lines)


def compute_mean_stats(stats: list[KitStats]) -> KitStats:
    """Figure-wise mean of several kits' statistics (e.g. one kit per seed)."""
    if not stats:
        raise ValueError("need at least one kit's statistics")
    values = tuple((k, float(np.mean([s.as_dict()[k] for s in stats]))) for k in FIGURES)
    return KitStats(
        frames=sum(s.frames for s in stats), objects=sum(s.objects for s in stats), values=values
    )


def format_seeds_table(
    reference: KitStats,
    kits: list[tuple[str, KitStats]],
    *,
    mean_tolerance: float = 0.1,
    each_tolerance: float = 0.2,
) -> str:
    """Markdown table: reference, each kit, their mean, the mean's relative deviation and the
    worst kit's, and ``ok`` when mean <= ``mean_tolerance`` and every kit <= ``each_tolerance``."""
    mean = compute_mean_stats([st for _, st in kits])
    mean_err = compute_relative_error(mean, reference)
    errs = [compute_relative_error(st, reference) for _, st in kits]
    names = " | ".join(name for name, _ in kits)
    lines = [
        f"| figure | real | {names} | mean | mean diff | worst diff | |",
        "|---|---|" + "---|" * len(kits) + "---|---|---|---|",
    ]
    fails = 0
    for key in FIGURES:
        fmt = [_cell(key, st) for st in (reference, *(st for _, st in kits), mean)]
        worst = max(e[key] for e in errs)
        ok = mean_err[key] <= mean_tolerance and worst <= each_tolerance
        fails += not ok
        lines.append(
            f"| {key} | "
            + " | ".join(fmt)
            + f" | {100 * mean_err[key]:.1f}% | {100 * worst:.1f}% | {'ok' if ok else 'OFF'} |"
        )
    lines.append(
        f"| frames | {reference.frames} | "
        + " | ".join(str(st.frames) for _, st in kits)
        + f" | {mean.frames} | | | {fails} off |"
    )
    return "\n".join(lines)
