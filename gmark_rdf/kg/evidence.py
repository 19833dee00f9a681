"""Stage 1, local evidence: every agent's observations as arrays in the ego frame."""

from __future__ import annotations

from itertools import chain

import numpy as np

from gmark_rdf.kg.model import LocalEvidence
from gmark_rdf.scene.model import CLASSES, Scene

_CLASS_INDEX = {c: i for i, c in enumerate(CLASSES)}


def build_local_evidence(scene: Scene) -> LocalEvidence:
    """Agent and observation arrays of the scene's current frame (source relation = agent_index)."""
    agents = scene.agents
    observations = scene.observations
    n = len(observations)
    agent_pos = {a.agent_id: i for i, a in enumerate(agents)}
    agent_index = np.fromiter((agent_pos[o.agent_id] for o in observations), np.int64, n)
    class_index = np.fromiter((_CLASS_INDEX[o.cls] for o in observations), np.int64, n)
    rows = [
        (
            o.x_m,
            o.y_m,
            o.confidence,
            o.length_m,
            o.width_m,
            o.yaw_rad,
            *(o.velocity_mps if o.velocity_mps is not None else (np.nan, np.nan)),
            o.range_m,
        )
        for o in observations
    ]
    # fromiter over the flattened rows: several times faster than np.array on a list of tuples
    num = np.fromiter(chain.from_iterable(rows), np.float64, 9 * n).reshape(n, 9)
    return LocalEvidence(
        scene=scene,
        agents=agents,
        observations=observations,
        agent_index=agent_index,
        class_index=class_index,
        xy=num[:, 0:2],
        confidence=num[:, 2],
        size_m=num[:, 3:5],
        yaw_rad=num[:, 5],
        velocity_mps=num[:, 6:8],
        range_m=num[:, 8],
    )


TrackHistory = dict[tuple[str, str], list[tuple[float, float, float]]]


def collect_track_history(scene: Scene) -> TrackHistory:
    """Earlier positions per (agent id, track id): rows (t_s, x_m, y_m) from the history, oldest
    first. Each agent's own tracker links them; nothing is associated across agents here."""
    tracks: TrackHistory = {}
    for frame in scene.history:
        for agent in frame.agents:
            for o in agent.observations:
                if o.track_id is not None:
                    tracks.setdefault((agent.agent_id, o.track_id), []).append(
                        (frame.timestamp_s, o.x_m, o.y_m)
                    )
    return tracks
