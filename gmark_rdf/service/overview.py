"""What the scene viewer draws, read from a stored scene graph: the JSON behind ``GET /view``.

Two reads, both over any :class:`SceneStore` with ``queries/view_*.rq`` and ``agents.rq``
(values bound as typed terms):

* :func:`recent_scenes` — the stored scenes, newest first by the scene's own timestamp (the
  store keeps no ingest time; ties by id), a page at a time, with their CAV and hypothesis
  counts.
* :func:`scene_overview` — one scene as the bird's-eye view draws it: every CAV (pose, sensor
  range, velocity, latency, planned trajectory) and every hypothesis (box, class, scores,
  provenance, vis(h, a) and the occluder for every CAV, spatial and planning relations per
  CAV). Nothing is computed here that the graph does not state: ``status`` is the evidence
  status (``ego-only``, ``partner-only``, ``cooperative``), ``candidate`` whether it is a
  single-detection ``gmark:CandidateHypothesis``.
"""

from __future__ import annotations

from typing import Any, Final

import pyoxigraph as ox

from gmark_rdf.errors import NO_EGO, NotFoundError, reading_stored_graph, stored_graph_error
from gmark_rdf.rdf import iri
from gmark_rdf.rdf.sparql import load_query
from gmark_rdf.rdf.store import Row, SceneStore

GMARK: Final = "https://w3id.org/gmark/ns#"
STATUS: Final = {"EgoOnly": "ego-only", "PartnerOnly": "partner-only",
                 "Cooperative": "cooperative"}
SPATIAL: Final = ("frontOf", "behind", "leftOf", "rightOf", "near", "coincidesWith")
PLANNING: Final = ("nearTrajectory", "pathRelevant")


def _local(value: str) -> str:
    return value.rsplit("#", 1)[-1]


def _num(term: ox.Literal | None) -> float | None:
    return None if term is None else float(term.value)


def _bool(term: ox.Literal) -> bool:
    return term.value in ("true", "1")


def recent_scenes(store: SceneStore, offset: int, limit: int) -> dict[str, Any]:
    """A page of the stored scenes, newest first (see the module docstring)."""
    rows = store.select(load_query("view_scenes"))
    page = []
    for r in rows[offset:offset + limit]:
        counts = store.select(load_query("view_scene_counts"), {"scene": r["scene"]})
        n = {k: int(counts[0][k].value) if counts else 0 for k in ("agents", "hypotheses")}
        page.append({"scene_id": r["id"].value, "timestamp_s": float(r["t"].value), **n})
    return {"total": len(rows), "offset": offset, "limit": limit, "scenes": page}


def _agents(rows: list[Row]) -> list[dict[str, Any]]:
    """The CAVs from ``agents.rq`` rows (one per waypoint), ego first, then by id."""
    agents: dict[str, dict[str, Any]] = {}
    plans: dict[str, dict[int, list[float]]] = {}
    for r in rows:
        key = r["a"].value
        if key not in agents:
            vx, vy = _num(r["vx"]), _num(r["vy"])
            agents[key] = {
                "iri": key, "id": r["agentId"].value,
                "role": "ego" if r["type"].value == GMARK + "EgoVehicle" else "partner",
                "x_m": float(r["x"].value), "y_m": float(r["y"].value),
                "yaw_rad": float(r["yaw"].value), "sensor_range_m": float(r["range"].value),
                "velocity_mps": None if vx is None or vy is None else [vx, vy],
                "latency_s": _num(r["latency"]) or 0.0, "trajectory_dt_s": _num(r["dt"])}
            plans[key] = {}
        if r["k"] is not None:
            plans[key][int(r["k"].value)] = [float(r["wx"].value), float(r["wy"].value)]
    for key, a in agents.items():
        a["planned_trajectory"] = [plans[key][k] for k in sorted(plans[key])]
    return sorted(agents.values(), key=lambda a: (a["role"] != "ego", a["id"]))


def _hypotheses(rows: list[Row], links: list[Row], agent_ids: list[str]
                ) -> list[dict[str, Any]]:
    hyps: dict[str, dict[str, Any]] = {}
    for r in rows:
        status = STATUS[_local(r["status"].value)]
        hyps[r["h"].value] = {
            "iri": r["h"].value, "id": r["hypId"].value, "class": _local(r["cls"].value).lower(),
            "x_m": float(r["x"].value), "y_m": float(r["y"].value),
            "length_m": float(r["length"].value), "width_m": float(r["width"].value),
            "yaw_rad": float(r["yaw"].value), "confidence": float(r["conf"].value),
            "uncertainty": float(r["u"].value), "disagreement": float(r["gamma"].value),
            "spread_m": _num(r["spread"]), "status": status, "candidate": _bool(r["candidate"]),
            "supporting_agents": [],
            "visibility": {}, "relations": {a: [] for a in agent_ids}}
    for r in links:
        h = hyps.get(r["h"].value)
        if h is None:  # a hypothesis missing a drawn property; the shapes forbid it
            continue
        agent, kind = r["agentId"].value, r["kind"].value
        if kind == "provenance":
            h["supporting_agents"].append(agent)
        elif kind == "visibility":
            occ = r["occluder"]
            h["visibility"][agent] = {"visibility": _local(r["value"].value).lower(),
                                      "occluded_by": None if occ is None else occ.value}
        else:
            h["relations"].setdefault(agent, []).append(_local(r["value"].value))
    order = {name: k for k, name in enumerate((*SPATIAL, *PLANNING))}
    for h in hyps.values():
        h["supporting_agents"].sort()
        h["visibility"] = dict(sorted(h["visibility"].items()))
        for names in h["relations"].values():
            names.sort(key=order.__getitem__)
    return sorted(hyps.values(), key=lambda h: _hyp_order(h["id"]))


def _hyp_order(hyp_id: str) -> tuple[int, str]:
    """h2 before h10 (ids are ``h<k>``); anything else after, by text."""
    return (int(hyp_id[1:]), "") if hyp_id[1:].isdigit() else (1 << 62, hyp_id)


def scene_overview(store: SceneStore, scene_id: str) -> dict[str, Any]:
    """One stored scene as the viewer draws it (see the module docstring)."""
    bind = {"scene": ox.NamedNode(iri.scene_graph_iri(scene_id))}
    scene = store.select(load_query("view_scenes"), bind)
    if not scene:
        if store.has_scene(scene_id):  # triples, but no gmark:Scene (an update removed it)
            raise stored_graph_error(scene_id, "holds no gmark:Scene with a time")
        raise NotFoundError(f"no scene {scene_id!r} in the store (POST it to /kg first)")
    with reading_stored_graph(scene_id):
        agents = _agents(store.select(load_query("agents"), bind))
        hyps = _hypotheses(store.select(load_query("view_hypotheses"), bind),
                           store.select(load_query("view_links"), bind), [a["id"] for a in agents])
        t = float(scene[0]["t"].value)
    ego = next((a["id"] for a in agents if a["role"] == "ego"), None)
    if ego is None:
        raise stored_graph_error(scene_id, NO_EGO)
    return {"scene_id": scene_id, "graph": bind["scene"].value,
            "timestamp_s": t, "ego": ego,
            "relation_kinds": {"spatial": list(SPATIAL), "planning": list(PLANNING)},
            "agents": agents, "hypotheses": hyps}
