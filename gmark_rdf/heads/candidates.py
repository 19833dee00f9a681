"""Q1–Q4 candidates: the benchmark's label geometry applied to the boxes a method believes in.

The official generator labels a frame from its ground-truth boxes (BENCHMARK.md §4,
``gmark_rdf.qa.geometry``); a head has detections instead. This module runs the *same* label
rules on an :class:`~gmark_rdf.heads.objects.ObjectTable` (KG hypotheses, fused objects or single
detections, whichever a method builds), under one of the generator's rule sets
(``gmark_rdf.qa.rules``): ``official`` reproduces the labels, quirks included; ``corrected`` is
what a vehicle should be told. ``gmark_rdf/heads/SEMANTICS.md`` lists every rule beside the
official generator's, head by head.

``compute_candidates`` lists *more* than the answer — up to ``max_candidates`` notable rows within
``candidate_radius_m`` and as many sweep occluders — with their rule rank, so a learned head
(``gmark_rdf.heads.learned``) can accept and re-rank them; ``rule_answer`` is the rule's own pick.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from gmark_rdf.heads.objects import CavState, ObjectTable
from gmark_rdf.qa.geometry import (
    LOOP_OCCLUDER_BOXES,
    MAX_ANSWER_OBJECTS,
    NOTABLE_RADIUS_M,
    box_corners_one,
    compute_box_corners_bev,
    compute_notable_ranking,
    compute_occluders,
    occluders_loop,
)
from gmark_rdf.qa.rules import Rules
from gmark_rdf.scene.model import FloatArray

HORIZON_STEPS = 30
STEP_S = 0.1


@dataclass(frozen=True, slots=True, kw_only=True)
class CandidateConfig:
    """Which rows are candidates, and how many."""

    min_confidence: float = 0.3  # rows below are no boxes at all (detector clutter)
    radius_m: float = NOTABLE_RADIUS_M  # the label's notable radius
    candidate_radius_m: float = NOTABLE_RADIUS_M  # list notable candidates up to this
    max_candidates: int = MAX_ANSWER_OBJECTS  # per list (notable, occluders)

    def __post_init__(self) -> None:
        if not 0.0 <= self.min_confidence <= 1.0:
            raise ValueError("min_confidence must be in [0, 1]")
        if not 0 < self.radius_m <= self.candidate_radius_m:
            raise ValueError("need 0 < radius_m <= candidate_radius_m (metres)")
        if self.max_candidates < MAX_ANSWER_OBJECTS:
            raise ValueError(f"max_candidates must be >= {MAX_ANSWER_OBJECTS}")


@dataclass(frozen=True, slots=True, kw_only=True)
class Candidates:
    """Candidate rows of one (table, asker), each list in rule order (best first)."""

    notable: tuple[int, ...]  # rows by ascending min distance to the asker's future
    notable_distance_m: tuple[float, ...]  # that distance per notable row
    occluders: tuple[int, ...]  # rows in the order the occluder sweep picks them
    viewpoint: FloatArray  # (2,) where the sweep looked from


@lru_cache(maxsize=8)
def _sample_times(horizon_s: float) -> FloatArray:
    """(30,) the sample times of :func:`compute_future_samples` (read-only)."""
    t = np.asarray(STEP_S * np.arange(1, HORIZON_STEPS + 1) * (horizon_s / 3.0), np.float64)
    t.flags.writeable = False
    return t


def compute_future_samples(asker: CavState, horizon_s: float = 3.0) -> FloatArray:
    """(30, 2) the asker's planned positions at 0.1 … 3.0 s: linear between its location (t = 0)
    and its waypoints (every ``plan_dt_s``), the last waypoint held; its location without a
    plan."""
    t = _sample_times(horizon_s)
    if len(asker.plan_xy) == 0:
        return np.repeat(asker.xy[None], HORIZON_STEPS, axis=0)
    k = len(asker.plan_xy)
    times = asker.plan_dt_s * np.arange(k + 1)
    pts = np.empty((2, k + 1))  # x, y of the location and the waypoints
    pts[:, 0] = asker.xy
    pts[:, 1:] = asker.plan_xy.T
    out = np.empty((HORIZON_STEPS, 2))
    out[:, 0] = np.interp(t, times, pts[0])
    out[:, 1] = np.interp(t, times, pts[1])
    return out


def sweep_viewpoint(table: ObjectTable, rules: Rules) -> FloatArray:
    """Official: CAV_1's location for every asker — CAV_1 is the partner whose agent id sorts
    first (in V2V4Real, the only one); corrected: the asker's own."""
    partners = sorted(
        (c for c in (table.asker, *table.others) if c.role == "partner"), key=lambda c: c.agent_id
    )
    if not rules.nq2_viewpoint_is_cav1 or not partners:
        return table.asker.xy
    return partners[0].xy


def compute_candidates(
    table: ObjectTable, rules: Rules, cfg: CandidateConfig | None = None
) -> Candidates:
    """Notable and occluder candidates of ``table`` for its asker under ``rules``."""
    cfg = cfg or CandidateConfig()
    rows = np.flatnonzero(table.confidence >= cfg.min_confidence)
    heading = (np.cos(table.asker.yaw_rad), np.sin(table.asker.yaw_rad))
    xy = table.xy[rows]
    ranked = compute_notable_ranking(
        compute_future_samples(table.asker),
        xy,
        rows,
        table.asker.xy,
        rules=rules,
        asker_heading=heading,
        radius_m=cfg.candidate_radius_m,
    )[: cfg.max_candidates]
    viewpoint = sweep_viewpoint(table, rules)
    if len(rows) <= LOOP_OCCLUDER_BOXES:  # on Python floats: the same values, fewer calls
        xy_list = xy.tolist()
        size, yaw = table.size_m[rows].tolist(), table.yaw_rad[rows].tolist()

        def corners_of(i: int) -> list[list[float]]:  # only the boxes the sweep reaches
            (x, y), (length, w) = xy_list[i], size[i]
            return box_corners_one(x, y, length, w, yaw[i])

        occ = occluders_loop(viewpoint.tolist(), xy_list, corners_of, rules, cfg.max_candidates)
    else:
        boxes = np.column_stack([xy, table.size_m[rows], table.yaw_rad[rows]])
        occ = compute_occluders(
            viewpoint, xy, compute_box_corners_bev(boxes), rules=rules, limit=cfg.max_candidates
        )
    return Candidates(
        notable=tuple(n.object_id for n in ranked),
        notable_distance_m=tuple(n.distance_m for n in ranked),
        occluders=tuple(int(rows[i]) for i in occ),
        viewpoint=viewpoint,
    )


def sentence_order(table: ObjectTable, picked: list[int]) -> list[int]:
    """``picked`` rows in the answers' sentence order: by x² + y² (distance to the ego origin)."""
    return sorted(picked, key=lambda k: (float(table.xy[k] @ table.xy[k]), k))


def rule_answer(
    table: ObjectTable, cand: Candidates, task: str, cfg: CandidateConfig | None = None
) -> list[int]:
    """Rows of the rule's answer to ``task`` (q1..q4) in sentence order: the 3 nearest notable
    candidates within ``radius_m`` (Q1/Q3 their visible / not-visible part), or the first 3
    occluders of the sweep."""
    cfg = cfg or CandidateConfig()
    if task == "q2":
        return list(cand.occluders[:MAX_ANSWER_OBJECTS])
    top = [
        k
        for k, d in zip(cand.notable, cand.notable_distance_m, strict=True)
        if d < cfg.radius_m
    ][:MAX_ANSWER_OBJECTS]
    listed = sentence_order(table, top)
    if task == "q1":
        return [k for k in listed if table.visible[k]]
    if task == "q3":
        return [k for k in listed if not table.visible[k]]
    return listed
