"""Containers of the KG stages: local evidence, hypotheses and the enriched KG.

Per-hypothesis quantities are numpy arrays indexed by hypothesis (H rows); per
(hypothesis, agent) quantities are (H, A) arrays with agents in scene order.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Final

import numpy as np
import numpy.typing as npt

from gmark_rdf.kg.config import AssociationConfig
from gmark_rdf.scene.model import Agent, FloatArray, Observation, Scene

IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]


class Visibility(IntEnum):
    """vis(h, a): observed by a; shadowed in a's range without an observation; or neither."""

    VISIBLE = 0
    OCCLUDED = 1
    UNCERTAIN = 2


class Status(IntEnum):
    """Who supports a hypothesis."""

    EGO_ONLY = 0
    PARTNER_ONLY = 1
    COOPERATIVE = 2


class Sector(IntEnum):
    """Where a hypothesis lies in an agent's own frame."""

    FRONT = 0
    BEHIND = 1
    LEFT = 2
    RIGHT = 3


VISIBILITY_NAMES: Final = ("visible", "occluded", "uncertain")


@dataclass(frozen=True, slots=True, kw_only=True)
class LocalEvidence:
    """Stage 1: agents and their observations as arrays (N observations, A agents)."""

    scene: Scene
    agents: tuple[Agent, ...]
    observations: tuple[Observation, ...]
    agent_index: IntArray  # (N,) index into agents of each observation's source
    class_index: IntArray  # (N,) index into CLASSES
    xy: FloatArray  # (N, 2) ego frame, metres
    confidence: FloatArray  # (N,)
    size_m: FloatArray  # (N, 2) length, width
    yaw_rad: FloatArray  # (N,)
    velocity_mps: FloatArray  # (N, 2), NaN where unknown
    range_m: FloatArray  # (N,) from the observing agent (Observation.range_m)


@dataclass(frozen=True, slots=True, kw_only=True)
class Hypotheses:
    """Stage 2: object hypotheses made by conservative association (H rows)."""

    support: tuple[tuple[int, ...], ...]  # observation indices of each hypothesis
    class_index: IntArray  # (H,)
    xy: FloatArray  # (H, 2) fused position (kg.associate: precision- or confidence-weighted)
    confidence: FloatArray  # (H,) noisy-or 1 - prod(1 - c)
    size_m: FloatArray  # (H, 2) confidence-weighted mean length, width
    yaw_rad: FloatArray  # (H,) yaw of the most confident support
    spread_m: FloatArray  # (H,) confidence-weighted RMS distance of the support to xy
    is_candidate: BoolArray  # (H,) exactly one supporting observation
    cluster_of: IntArray  # (N,) the hypothesis each observation supports

    def __len__(self) -> int:
        return len(self.support)


@dataclass(frozen=True, slots=True, kw_only=True)
class FrameHypotheses:
    """The hypotheses of one history frame: where they were, and their predecessors (in the
    newest older frame that saw the object: a chain bridges frames that missed it)."""

    t_s: float
    xy: FloatArray  # (Hf, 2) ego frame of the current frame
    class_index: IntArray  # (Hf,)
    predecessor_frame: IntArray  # (Hf,) index of the predecessor's history frame, -1 if none
    predecessor: IntArray  # (Hf,) index into that frame, -1 if none


@dataclass(frozen=True, slots=True, kw_only=True)
class TemporalLinks:
    """Predecessors of the current hypotheses and the motion of their chains (H rows)."""

    frames: tuple[FrameHypotheses, ...]  # history frames, oldest first
    predecessor_frame: IntArray  # (H,) index into frames of the predecessor's frame, -1 if none
    predecessor: IntArray  # (H,) index into that frame, -1 if none
    track_xy: tuple[
        FloatArray, ...
    ]  # per hypothesis (M, 3) chain rows (t_s, x_m, y_m), oldest first
    age_s: FloatArray  # (H,)
    track_velocity_mps: FloatArray  # (H, 2), NaN without a predecessor
    heading_rad: FloatArray  # (H,)
    turn_rate_rad_s: FloatArray  # (H,)

    def chain(self, k: int) -> list[tuple[int, int]]:
        """(frame index, hypothesis index) of hypothesis k's predecessors, newest first."""
        return chain_back(self.frames, int(self.predecessor_frame[k]), int(self.predecessor[k]))


def chain_back(
    frames: tuple[FrameHypotheses, ...] | list[FrameHypotheses], f: int, j: int
) -> list[tuple[int, int]]:
    """(frame, index) of the chain that ends at hypothesis ``j`` of history frame ``f``, newest
    first (empty for f or j = -1)."""
    out: list[tuple[int, int]] = []
    while j >= 0 and f >= 0:
        out.append((f, j))
        frame = frames[f]
        f, j = int(frame.predecessor_frame[j]), int(frame.predecessor[j])
    return out


@dataclass(frozen=True, slots=True, kw_only=True)
class EnrichedKG:
    """Stage 3: hypotheses with provenance, visibility, uncertainty, conflict and relations."""

    evidence: LocalEvidence
    hypotheses: Hypotheses
    supported_by: BoolArray  # (H, A) agent a contributed an observation
    status: IntArray  # (H,) Status
    visibility: IntArray  # (H, A) Visibility
    occluder: (
        IntArray  # (H, A) hypothesis index shadowing h from a, -1 if none; -2-k: agent k's body
    )
    distance_m: FloatArray  # (H, A) centre distance to each agent
    longitudinal_m: FloatArray  # (H, A) offset along each agent's heading
    lateral_m: FloatArray  # (H, A) offset to each agent's right (+)
    sector: IntArray  # (H, A) Sector in the agent's frame
    near: BoolArray  # (H, A)
    coincides: BoolArray  # (H, A) the hypothesis is (within 2 m of) the agent's own body
    path_distance_m: FloatArray  # (H, A) to agent a's planned path; inf without one
    path_time_s: FloatArray  # (H, A) time along a's plan of the closest point; NaN without one
    near_trajectory: BoolArray  # (H, A)
    path_relevant: BoolArray  # (H, A)
    relevance: FloatArray  # (H,) r_h from the ego's planned path
    uncertainty: FloatArray  # (H,) u_h
    disagreement: FloatArray  # (H,) gamma_h
    class_conflict: FloatArray  # (H,) share of conflicting-class claims near h
    free_space_conflict: BoolArray  # (H,) partner-only claim in the ego's unobstructed range
    trust: FloatArray  # (H,) in [0, 1]: what the ego's own view leaves of a claim (kg.trust)
    conflicts_ego_free_space: BoolArray  # (H,) trust below the flag threshold
    cooperative: BoolArray  # (H,) supported by >= 2 agents
    low_conflict: BoolArray  # (H,)
    velocity_mps: FloatArray  # (H, 2) reported, else from the temporal chain; NaN if neither
    history_xy: tuple[FloatArray, ...]  # per hypothesis (M, 3) chain (t_s, x_m, y_m), oldest first
    temporal: TemporalLinks  # predecessors in the history and the chains' motion (kg.temporal)
    association: AssociationConfig  # what the hypotheses were made with (the graph's plan)

    @property
    def scene(self) -> Scene:
        return self.evidence.scene

    @property
    def agents(self) -> tuple[Agent, ...]:
        return self.evidence.agents

    def agent_index(self, agent_id: str) -> int:
        for i, a in enumerate(self.evidence.agents):
            if a.agent_id == agent_id:
                return i
        raise KeyError(agent_id)

    def __len__(self) -> int:
        return len(self.hypotheses)
