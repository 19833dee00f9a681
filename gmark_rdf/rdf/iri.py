"""IRI minting: every IRI of a scene's graph comes from these deterministic functions."""

from __future__ import annotations

from functools import lru_cache
from typing import Final
from urllib.parse import quote, unquote

BASE: Final = "https://w3id.org/gmark/scene/"


@lru_cache(maxsize=1 << 16)
def seg(text: str, safe: str = "") -> str:
    """One percent-encoded path segment, ``safe`` characters kept (cached: ids repeat within
    and across scenes).

    A segment of dots only (``.``, ``..``) is encoded too (``%2E``): IRI resolution and
    normalization would otherwise remove it, so relative references could not name it.
    """
    s = quote(text, safe=safe)
    return s.replace(".", "%2E") if not s.strip(".") else s


def scene_graph_iri(scene_id: str) -> str:
    """The named graph (and prov:Bundle) of a scene."""
    return BASE + seg(scene_id)


def scene_id_from_graph_iri(iri: str) -> str | None:
    if not iri.startswith(BASE):
        return None
    rest = iri[len(BASE) :]
    return None if "/" in rest else unquote(rest)


def agent_iri(scene_id: str, agent_id: str) -> str:
    return f"{scene_graph_iri(scene_id)}/agent/{seg(agent_id)}"


def perception_iri(scene_id: str, agent_id: str) -> str:
    return f"{agent_iri(scene_id, agent_id)}/perception"


def sensor_iri(scene_id: str, agent_id: str) -> str:
    return f"{agent_iri(scene_id, agent_id)}/lidar"


def trajectory_iri(scene_id: str, agent_id: str) -> str:
    return f"{agent_iri(scene_id, agent_id)}/plan"


def waypoint_iri(scene_id: str, agent_id: str, k: int) -> str:
    return f"{trajectory_iri(scene_id, agent_id)}/{k}"


def observation_iri(scene_id: str, obs_id: str) -> str:
    return f"{scene_graph_iri(scene_id)}/obs/{seg(obs_id)}"


def hypothesis_iri(scene_id: str, hyp_id: str) -> str:
    return f"{scene_graph_iri(scene_id)}/hyp/{seg(hyp_id)}"


def perspective_iri(scene_id: str, hyp_id: str, agent_id: str) -> str:
    return f"{hypothesis_iri(scene_id, hyp_id)}/view/{seg(agent_id)}"


def track_state_iri(scene_id: str, hyp_id: str, back: int) -> str:
    """The ``back``-th member of hypothesis ``hyp_id``'s temporal chain counted from the scene
    (1 = its predecessor): named by what the graph holds, so a reloaded KG writes the same
    IRIs."""
    return f"{hypothesis_iri(scene_id, hyp_id)}/track/{back}"


def association_iri(scene_id: str) -> str:
    return f"{scene_graph_iri(scene_id)}/association"


def plan_iri(scene_id: str) -> str:
    return f"{association_iri(scene_id)}/plan"


def gate_iri(scene_id: str, cls: str) -> str:
    return f"{plan_iri(scene_id)}/gate/{seg(cls)}"


def hyp_id(index: int) -> str:
    """Hypothesis ids are their rank in first-observation order: ``h0``, ``h1``, …"""
    return f"h{index}"
