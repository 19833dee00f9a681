"""NQ6 head: where the other CAV goes (its shared plan) and whether it is notable to the asker.

The question's context gives the other CAV's location and 6-waypoint plan (``CAV_k is at L. Its
planned future trajectory is TE6. Notable object context: <predicted NQ4>``). The answer
repeats the location, the official action classifier on the plan (interpolated linearly to
0.1 s steps from the location), and the plan's 3 s waypoint.

Notability is the label's definition (BENCHMARK.md §4: the other CAV's *current* box among the
asker's notable objects): the Q4 rule (``heads.retrieval.select_rows``, under the retrieval
config's semantics) run over the asker's object table with the other CAV added at its stated
location (rows within ``cav_match_m`` of it are that CAV's body); notable iff that row is in
the Q4 answer. The official generator only has the CAV's box when the asker annotated it; the
rule adds it whether or not a detection shows it (the learned head weighs that evidence).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from gmark_rdf.heads.motion import compute_plan_future, context_of
from gmark_rdf.heads.objects import CavState, ObjectTable
from gmark_rdf.heads.retrieval import RetrievalConfig, select_rows
from gmark_rdf.qa import text as T
from gmark_rdf.qa.classes import compute_action

_PHRASE_RE = re.compile(
    r"(CAV_EGO|CAV_1) is at \(([-\d.eE+]+),([-\d.eE+]+)\)\. Its planned future trajectory is "
    r"(\[[^\]]*\])"
)
_NAME_TO_ASKER = {"CAV_EGO": "ego", "CAV_1": "1"}


@dataclass(frozen=True, slots=True, kw_only=True)
class NotabilityConfig:
    cav_match_m: float = 2.0
    retrieval: RetrievalConfig = field(default_factory=RetrievalConfig)

    def __post_init__(self) -> None:
        if not self.cav_match_m > 0:
            raise ValueError("cav_match_m must be > 0 metres")


@dataclass(frozen=True, slots=True, kw_only=True)
class OtherCav:
    """The other CAV as the NQ6 question states it."""

    name: str  # "ego" or "1" (``qa.text.CAV_NAMES`` keys)
    xy: np.ndarray  # (2,)
    plan_xy: np.ndarray  # (6, 2) at 0.5 s steps


def parse_other_cav(question: str) -> OtherCav | None:
    m = _PHRASE_RE.search(context_of(question))
    if m is None:
        return None
    plan, _ = T.parse_trajectory(m.group(4), 6)
    return OtherCav(
        name=_NAME_TO_ASKER[m.group(1)],
        xy=np.array([float(m.group(2)), float(m.group(3))]),
        plan_xy=plan,
    )


def with_other_cav(table: ObjectTable, other: OtherCav, cav_match_m: float) -> ObjectTable:
    """The table with the other CAV's body as its last row (rows within ``cav_match_m`` of the
    CAV's location are that body and are dropped)."""
    keep = np.linalg.norm(table.xy - other.xy, axis=1) >= cav_match_m
    return replace(
        table,
        xy=np.vstack([table.xy[keep], other.xy]),
        velocity_mps=np.vstack([table.velocity_mps[keep], [[np.nan, np.nan]]]),
        size_m=np.vstack([table.size_m[keep], [[4.6, 1.9]]]),
        yaw_rad=np.append(table.yaw_rad[keep], 0.0),
        confidence=np.append(table.confidence[keep], 1.0),
        visible=np.append(table.visible[keep], True),
        history=(*(h for h, k in zip(table.history, keep, strict=True) if k), np.empty((0, 3))),
        labels=(),
        # the kept rows' body marks, then this CAV's body (a table without marks stays without)
        body_of=(*(b for b, k in zip(table.body_of, keep, strict=True) if k), other.name)
        if table.body_of
        else (),
    )


def compute_is_notable(table: ObjectTable, other: OtherCav, cfg: NotabilityConfig) -> bool:
    with_cav = with_other_cav(table, other, cfg.cav_match_m)
    return len(with_cav) - 1 in select_rows(with_cav, ("q4",), cfg.retrieval)["q4"]


#: Decides notability from the table, the other CAV and the rule's verdict (a learned head).
NotableDecider = Callable[[ObjectTable, OtherCav, bool], bool]


def answer_nq6(
    table: ObjectTable,
    question: str,
    cfg: NotabilityConfig | None = None,
    decide: NotableDecider | None = None,
) -> str:
    """NQ6 answer (see the module docstring); without a parsable context, the table's other CAV.
    ``decide`` overrides the rule's verdict (it is given the rule's as evidence)."""
    cfg = cfg or NotabilityConfig()
    other = parse_other_cav(question)
    if other is None:
        if not table.others:
            return T.NQ6_NO_OTHER_CAV
        cav = table.others[0]
        other = OtherCav(
            name="1" if table.asker.agent_id == "ego" else "ego", xy=cav.xy, plan_xy=cav.plan_xy
        )
    cav_state = CavState(
        agent_id=other.name,
        xy=other.xy,
        yaw_rad=0.0,
        plan_xy=other.plan_xy,
        plan_dt_s=0.5,
        sensor_range_m=0.0,
    )
    fut = compute_plan_future(cav_state)
    notable = compute_is_notable(table, other, cfg)
    return T.answer_nq6(
        other_cav=other.name,
        location=(float(other.xy[0]), float(other.xy[1])),
        action=compute_action(other.xy, fut),
        future=(float(fut[-1, 0]), float(fut[-1, 1])),
        is_notable=notable if decide is None else decide(table, other, notable),
    )
