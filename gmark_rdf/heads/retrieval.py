"""Q1–Q4 retrieval heads: candidates by SPARQL over a scene graph or from the in-memory KG, the
label rules of ``gmark_rdf.heads.candidates`` on them, every object traceable to its hypothesis.

Two engines, one rule: the SPARQL path reads the scene's boxes and CAVs from the stored graph
(``queries/boxes.rq``, ``queries/agents.rq``) — the traceable candidate generator — and the
in-memory path takes the same table from the KG (``heads.objects.table_from_kg``); both run
``compute_candidates`` and the same selection, and tests hold the answers equal.

Trust (``trust=True``, the default): the hypotheses that conflict with the ego's free space
(``kg.trust``: claimed by partners alone where the ego sees free space; the SPARQL path reads
them with ``queries/untrusted.rq``) are left out of the candidates (``without_flagged``);
``trust=False`` keeps them. Every answer says which applied (``Answer.trust``).

Semantics (``RetrievalConfig.semantics``), the generator's rule sets (``gmark_rdf.qa.rules``,
the table in ``gmark_rdf/heads/candidates.py``): ``official`` answers what the V2V-GoT-QA labels
mean, quirks included (``gmark bench run`` uses it); ``corrected`` is what a vehicle should be
told (the asker's own box is never notable, "behind" follows its heading, Q2 looks from the
asker) and is the default of the service and the CLI. Visible (Q1/Q3) = the asker detected the
object, in both. An answer object within ``OTHER_CAV_MATCH_M`` (official: 1 m, the labels' rule;
corrected: 2 m) of another CAV is reported at that CAV's location, as the labels name a CAV.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Final

import numpy as np
import pyoxigraph as ox

from gmark_rdf.errors import InputError, NotFoundError, Problem, reading_stored_graph
from gmark_rdf.heads.candidates import (
    CandidateConfig,
    Candidates,
    compute_candidates,
    rule_answer,
)
from gmark_rdf.heads.objects import CavState, ObjectTable, table_from_kg, with_cav_bodies
from gmark_rdf.kg.model import VISIBILITY_NAMES, EnrichedKG
from gmark_rdf.qa.geometry import OTHER_CAV_MATCH_M
from gmark_rdf.qa.rules import RULE_SETS, Rules, get_rules
from gmark_rdf.qa.text import answer_nq1, answer_nq2, answer_nq3, answer_nq4
from gmark_rdf.rdf import iri
from gmark_rdf.rdf.sparql import load_query, with_values
from gmark_rdf.rdf.store import SceneStore
from gmark_rdf.scene.model import CLASSES

TASKS: Final = ("q1", "q2", "q3", "q4")
SEMANTICS: Final = tuple(RULE_SETS)
_SENTENCES: Final = {"q1": answer_nq1, "q2": answer_nq2, "q3": answer_nq3, "q4": answer_nq4}
CORRECTED_CAV_MATCH_M: Final = 2.0


@dataclass(frozen=True, slots=True, kw_only=True)
class RetrievalConfig:
    semantics: str = "corrected"  # "official" (the benchmark's labels) or "corrected"
    candidates: CandidateConfig = field(default_factory=CandidateConfig)

    def __post_init__(self) -> None:
        if self.semantics not in SEMANTICS:
            raise ValueError(f"semantics must be one of {SEMANTICS}, got {self.semantics!r}")

    @property
    def rules(self) -> Rules:
        return get_rules(self.semantics)

    @property
    def cav_match_m(self) -> float:
        return OTHER_CAV_MATCH_M if self.semantics == "official" else CORRECTED_CAV_MATCH_M


_DEFAULT_RETRIEVAL: Final = RetrievalConfig()


@dataclass(frozen=True, slots=True, kw_only=True)
class AnswerObject:
    """One object of an answer, traceable to its hypothesis, detections and CAVs."""

    iri: str | None  # the hypothesis (or CAV); None for a location no object matches
    kind: str  # "hypothesis" (every answer object today) or "agent"
    x_m: float
    y_m: float
    cls: str
    visibility: str | None  # vis(h, asker) for hypotheses
    supporting_agents: tuple[str, ...]
    supporting_observations: tuple[str, ...]
    located_at_agent: str | None = None  # the CAV whose location x_m, y_m report (see module)
    extra: dict[str, Any] = field(default_factory=dict)  # a task's own fields (Q5/Q7: future…)

    def to_dict(self) -> dict[str, Any]:
        return {
            "iri": self.iri,
            "kind": self.kind,
            "x_m": self.x_m,
            "y_m": self.y_m,
            "class": self.cls,
            "visibility": self.visibility,
            "supporting_agents": list(self.supporting_agents),
            "supporting_observations": list(self.supporting_observations),
            "located_at_agent": self.located_at_agent,
            **self.extra,
        }


@dataclass(frozen=True, slots=True, kw_only=True)
class Answer:
    task: str
    scene_id: str
    asker_id: str
    objects: tuple[AnswerObject, ...]
    sentence: str
    semantics: str = "corrected"
    heads: str = "rules"  # "rules" or "learned" (``heads.chain.HeadsConfig.heads``)
    trust: bool = True  # the heads used the KG's trust (``heads.chain.HeadsConfig.trust``)
    extra: dict[str, Any] = field(default_factory=dict)  # a task's own fields (Q8: speed…)

    def to_dict(self) -> dict[str, Any]:
        return {
            "task": self.task,
            "scene_id": self.scene_id,
            "asker": self.asker_id,
            "semantics": self.semantics,
            "heads": self.heads,
            "trust": self.trust,
            "answer": self.sentence,
            "objects": [o.to_dict() for o in self.objects],
            **self.extra,
        }


def check_task(task: str) -> str:
    t = task.lower()
    if t not in TASKS:
        raise InputError(
            f"unknown retrieval task {task!r}",
            [Problem(pointer="/task", found=repr(task), expected="one of " + ", ".join(TASKS))],
        )
    return t


def select_rows(
    table: ObjectTable, tasks: tuple[str, ...], cfg: RetrievalConfig
) -> dict[str, list[int]]:
    """Rows of the table answering each task, in sentence order (the rule head)."""
    cand: Candidates = compute_candidates(table, cfg.rules, cfg.candidates)
    return {t: rule_answer(table, cand, t, cfg.candidates) for t in tasks}


def without_flagged(table: ObjectTable, rows: np.ndarray) -> ObjectTable:
    """``table`` with ``rows`` (hypotheses that conflict with the ego's free space) at confidence
    0, below every candidate threshold: rows keep their indices, so answers still name the KG's
    hypotheses (CAV body rows follow the hypotheses and are never flagged)."""
    if not len(rows):
        return table
    confidence = table.confidence.copy()
    confidence[rows] = 0.0
    return replace(table, confidence=confidence)


def answer_points(
    table: ObjectTable, rows: list[int], cfg: RetrievalConfig
) -> list[tuple[tuple[float, float], str | None]]:
    """Each row's reported location and the CAV it is located at (another CAV's body): the
    first of ``table.others`` nearest the row within ``cfg.cav_match_m``, if any. One distance
    array for all (row, CAV) pairs: per-CAV numpy calls on 2-vectors were most of the cost."""
    if not rows:
        return []
    xy = table.xy[rows]
    points = xy.tolist()
    others = table.others
    if not others:
        return [((p[0], p[1]), None) for p in points]
    cav_xy = np.array([c.xy for c in others], dtype=np.float64).reshape(len(others), 2)
    diff = cav_xy[None] - xy[:, None]  # (R, C, 2): each CAV's location minus the row's
    dist = np.hypot(diff[..., 0], diff[..., 1]).tolist()
    out: list[tuple[tuple[float, float], str | None]] = []
    for p, row_d in zip(points, dist, strict=True):
        best, best_d = -1, cfg.cav_match_m
        for c, d in enumerate(row_d):
            if d < best_d:
                best, best_d = c, d
        if best < 0:
            out.append(((p[0], p[1]), None))
        else:
            cx, cy = cav_xy[best].tolist()
            out.append(((cx, cy), others[best].agent_id))
    return out


# ---------------------------------------------------------------- in-memory path


def answer_from_kg(
    kg: EnrichedKG,
    task: str,
    asker_id: str | None = None,
    cfg: RetrievalConfig | None = None,
    *,
    trust: bool = True,
) -> Answer:
    """Answer ``task`` for ``asker_id`` (default: the ego) from the in-memory KG."""
    return answer_all_from_kg(kg, asker_id, (task,), cfg, trust=trust)[0]


def answer_all_from_kg(
    kg: EnrichedKG,
    asker_id: str | None = None,
    tasks: tuple[str, ...] = TASKS,
    cfg: RetrievalConfig | None = None,
    *,
    trust: bool = True,
) -> list[Answer]:
    """Answer several tasks for one asker (the candidates are computed once; ``trust``: see the
    module docstring)."""
    checked = tuple(check_task(t) for t in tasks)
    cfg = cfg or _DEFAULT_RETRIEVAL
    asker_id = asker_id or kg.scene.ego.agent_id
    a = asker_index(kg, asker_id)
    table = with_cav_bodies(table_from_kg(kg, asker_id))
    if trust:
        table = without_flagged(table, np.flatnonzero(kg.conflicts_ego_free_space))
    rows_of = select_rows(table, checked, cfg)
    picked = sorted({k for rows in rows_of.values() for k in rows})
    # each row once: Q4's rows are Q1's and Q3's (immutable answer objects, shared)
    object_of = {
        k: kg_object(kg, k, a, xy, at)
        for k, (xy, at) in zip(picked, answer_points(table, picked, cfg), strict=True)
    }
    answers = []
    for task in checked:
        objects = tuple(object_of[k] for k in rows_of[task])
        answers.append(
            Answer(
                task=task,
                scene_id=kg.scene.scene_id,
                asker_id=asker_id,
                objects=objects,
                sentence=_sentence(task, objects),
                semantics=cfg.semantics,
                trust=trust,
            )
        )
    return answers


def _sentence(task: str, objects: tuple[AnswerObject, ...]) -> str:
    return _SENTENCES[task]([(o.x_m, o.y_m) for o in objects])


def asker_index(kg: EnrichedKG, asker_id: str) -> int:
    """The agent index of ``asker_id``; an input error naming the scene's agents otherwise."""
    try:
        return kg.agent_index(asker_id)
    except KeyError:
        ids = [ag.agent_id for ag in kg.agents]
        raise InputError(
            f"no agent {asker_id!r} in scene {kg.scene.scene_id!r}",
            [Problem(pointer="/asker", found=repr(asker_id), expected="one of " + ", ".join(ids))],
        ) from None


def kg_object(
    kg: EnrichedKG, k: int, a: int, xy: tuple[float, float], at: str | None
) -> AnswerObject:
    """Row ``k`` of the asker's table (``table_from_kg`` with ``with_cav_bodies``) as an answer
    object for asker ``a`` (agent index), reported at ``xy`` (``at``: the CAV whose location
    that is): hypothesis ``k``, or another CAV's body row (k past the hypotheses)."""
    if k >= len(kg):  # another CAV's body row (``with_cav_bodies``)
        agent = next(ag for ag in kg.agents if ag.agent_id == at)
        return _agent_object(iri.agent_iri(kg.scene.scene_id, agent.agent_id), xy, agent.agent_id)
    ev = kg.evidence
    members = sorted(kg.hypotheses.support[k], key=lambda m: ev.observations[m].obs_id)
    return AnswerObject(
        iri=iri.hypothesis_iri(kg.scene.scene_id, iri.hyp_id(k)),
        kind="hypothesis",
        x_m=xy[0],
        y_m=xy[1],
        cls=CLASSES[int(kg.hypotheses.class_index[k])],
        visibility=VISIBILITY_NAMES[int(kg.visibility[k, a])],
        supporting_agents=tuple(sorted({ev.observations[m].agent_id for m in members})),
        supporting_observations=tuple(ev.observations[m].obs_id for m in members),
        located_at_agent=at,
    )


# ---------------------------------------------------------------- SPARQL path

_VIS_NAMES: Final = {
    f"https://w3id.org/gmark/ns#{t}": n
    for t, n in zip(("Visible", "Occluded", "Uncertain"), VISIBILITY_NAMES, strict=True)
}
_VISIBLE_IRI: Final = "https://w3id.org/gmark/ns#Visible"
_EGO_IRI: Final = "https://w3id.org/gmark/ns#EgoVehicle"
_CLASS_NAMES: Final = {f"https://w3id.org/gmark/ns#{c.capitalize()}": c for c in CLASSES}


def answer_from_store(
    store: SceneStore,
    scene_id: str,
    task: str,
    asker_id: str,
    cfg: RetrievalConfig | None = None,
    *,
    trust: bool = True,
) -> Answer:
    """Answer ``task`` for ``asker_id`` by the SPARQL head over the stored scene graph."""
    return answer_all_from_store(store, scene_id, asker_id, (task,), cfg, trust=trust)[0]


def answer_all_from_store(
    store: SceneStore,
    scene_id: str,
    asker_id: str,
    tasks: tuple[str, ...] = TASKS,
    cfg: RetrievalConfig | None = None,
    *,
    trust: bool = True,
) -> list[Answer]:
    """Answer several tasks for one asker from the stored graph (two queries for the table, one
    for the flagged hypotheses with ``trust``, one for the support of the answer objects)."""
    checked = tuple(check_task(t) for t in tasks)
    cfg = cfg or _DEFAULT_RETRIEVAL
    if not store.has_scene(scene_id):
        raise NotFoundError(f"no scene {scene_id!r} in the store")
    graph = ox.NamedNode(iri.scene_graph_iri(scene_id))
    with reading_stored_graph(scene_id):  # the rows come from a graph updates may have changed
        table, nodes, vis = store_table(store, graph, scene_id, asker_id, cfg)
        if trust:
            table = without_flagged(table, _untrusted_rows(store, graph, nodes))
        rows_of = select_rows(table, checked, cfg)
        support = _support(
            store, graph, {nodes[k] for rows in rows_of.values() for k in rows if vis[k]}
        )
        answers = []
        for task in checked:
            rows = rows_of[task]
            objects = tuple(
                _store_object(nodes[k], xy, at, vis[k], support)
                for k, (xy, at) in zip(rows, answer_points(table, rows, cfg), strict=True)
            )
            answers.append(
                Answer(
                    task=task,
                    scene_id=scene_id,
                    asker_id=asker_id,
                    objects=objects,
                    sentence=_sentence(task, objects),
                    semantics=cfg.semantics,
                    trust=trust,
                )
            )
    return answers


def store_table(
    store: SceneStore, graph: ox.NamedNode, scene_id: str, asker_id: str, cfg: RetrievalConfig
) -> tuple[ObjectTable, list[ox.NamedNode], list[str | None]]:
    """The asker's object table read from the stored graph (rows in hypothesis id order, as
    the KG's, then the other CAVs' body rows: ``with_cav_bodies``), its rows' IRIs (a CAV's
    for a body row) and their vis(h, asker) names (None for a body row)."""
    cavs = _store_cavs(store, graph, scene_id)
    if not cavs:
        raise NotFoundError(
            f"scene {scene_id!r} has no CAVs in the store: its graph is not a gmark scene graph"
        )
    asker = next((c for c in cavs if c.agent_id == asker_id), None)
    if asker is None:
        ids = sorted(c.agent_id for c in cavs)
        raise InputError(
            f"no agent {asker_id!r} in scene {scene_id!r}",
            [Problem(pointer="/asker", found=repr(asker_id), expected="one of " + ", ".join(ids))],
        )
    bindings = {"scene": graph, "asker": ox.NamedNode(iri.agent_iri(scene_id, asker_id))}
    rows = store.select(load_query("boxes"), bindings)
    rows.sort(key=lambda r: int(r["hid"].value[1:]))
    n = len(rows)

    def col(name: str) -> np.ndarray:
        return np.array([float(r[name].value) for r in rows], dtype=np.float64)

    table = ObjectTable(
        asker=asker,
        others=tuple(c for c in cavs if c.agent_id != asker_id),
        xy=np.column_stack([col("x"), col("y")]).reshape(n, 2),
        velocity_mps=np.full((n, 2), np.nan),
        size_m=np.column_stack([col("length"), col("width")]).reshape(n, 2),
        yaw_rad=col("yaw"),
        confidence=col("conf"),
        visible=np.array([r["vis"].value == _VISIBLE_IRI for r in rows], dtype=bool),
        history=tuple(np.empty((0, 3)) for _ in rows),
        t_s=0.0,
    )
    nodes: list[ox.NamedNode] = [r["h"] for r in rows]
    vis: list[str | None] = [_VIS_NAMES[r["vis"].value] for r in rows]
    table = with_cav_bodies(table)
    for aid in table.body_of[n:]:
        nodes.append(ox.NamedNode(iri.agent_iri(scene_id, aid)))
        vis.append(None)
    return table, nodes, vis


def _store_cavs(store: SceneStore, graph: ox.NamedNode, scene_id: str) -> list[CavState]:
    """The scene's CAVs in scene order (ego first, then partners by agent id) with plans."""
    rows = store.select(load_query("agents"), {"scene": graph})
    by_agent: dict[str, dict[str, Any]] = {}
    for r in rows:
        aid = r["agentId"].value
        d = by_agent.setdefault(
            aid,
            {
                "xy": np.array([float(r["x"].value), float(r["y"].value)]),
                "yaw": float(r["yaw"].value),
                "range": float(r["range"].value),
                "role": "ego" if r["type"].value == _EGO_IRI else "partner",
                "dt": float(r["dt"].value) if r.get("dt") is not None else 0.5,
                "v": np.array([float(r["vx"].value), float(r["vy"].value)])
                if r.get("vx") is not None
                else None,
                "plan": {},
            },
        )
        if r.get("k") is not None:
            d["plan"][int(r["k"].value)] = (float(r["wx"].value), float(r["wy"].value))
    return [
        CavState(
            agent_id=aid,
            xy=d["xy"],
            yaw_rad=d["yaw"],
            plan_xy=np.array([d["plan"][k] for k in sorted(d["plan"])], dtype=np.float64).reshape(
                -1, 2
            ),
            plan_dt_s=d["dt"],
            sensor_range_m=d["range"],
            role=d["role"],
            velocity_mps=d["v"],
        )
        for aid, d in sorted(by_agent.items(), key=lambda kv: (kv[1]["role"] != "ego", kv[0]))
    ]


def _agent_object(node: str, xy: tuple[float, float], agent_id: str) -> AnswerObject:
    """A CAV's own body as an answer object: no detection supports it, the CAV reported it."""
    return AnswerObject(
        iri=node,
        kind="agent",
        x_m=xy[0],
        y_m=xy[1],
        cls="car",
        visibility=None,
        supporting_agents=(agent_id,),
        supporting_observations=(),
        located_at_agent=agent_id,
    )


def _store_object(
    node: ox.NamedNode,
    xy: tuple[float, float],
    at: str | None,
    vis: str | None,
    support: dict[str, tuple[str, list[tuple[str, str]]]],
) -> AnswerObject:
    if vis is None and at is not None:  # another CAV's body row
        return _agent_object(node.value, xy, at)
    cls, obs = support[node.value]
    return AnswerObject(
        iri=node.value,
        kind="hypothesis",
        x_m=xy[0],
        y_m=xy[1],
        cls=cls,
        visibility=vis,
        supporting_agents=tuple(sorted({agent for _, agent in obs})),
        supporting_observations=tuple(sorted(o for o, _ in obs)),
        located_at_agent=at,
    )


def _untrusted_rows(
    store: SceneStore, graph: ox.NamedNode, nodes: list[ox.NamedNode]
) -> np.ndarray:
    """The table rows (``nodes``: their IRIs) that conflict with the ego's free space."""
    flagged = {r["h"].value for r in store.select(load_query("untrusted"), {"scene": graph})}
    return np.array([k for k, n in enumerate(nodes) if n.value in flagged], dtype=np.intp)


def _support(
    store: SceneStore, graph: ox.NamedNode, nodes: set[ox.NamedNode]
) -> dict[str, tuple[str, list[tuple[str, str]]]]:
    """Class and (observation id, agent id) support of the answer ``nodes`` (one query)."""
    out: dict[str, tuple[str, list[tuple[str, str]]]] = {}
    if not nodes:
        return out
    query = with_values(load_query("support"), "h", sorted(nodes, key=lambda n: n.value))
    for r in store.select(query, {"scene": graph}):
        cls = _CLASS_NAMES.get(r["cls"].value, "unknown")
        out.setdefault(r["h"].value, (cls, []))[1].append((r["obsId"].value, r["agentId"].value))
    return out

