"""Q1–Q4 retrieval heads: by SPARQL over a scene graph (``queries/q*.rq``), and the same rules
evaluated directly on the in-memory KG (the fast path; tests hold the two equal).

Q4 "aware": hypotheses near the asker's planned path (< radius, segments), not behind it, not its
own body, confidence >= min_confidence; the 3 nearest to the path, ordered by distance to the ego
origin. Q1 / Q3: the visible / not-visible partition of the Q4 list. Q2: the boxes that shadow
hypotheses hidden from the asker (vis = occluded), 3 nearest to the asker, nearest first.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Final
from urllib.parse import unquote

import pyoxigraph as ox

from gmark_rdf.errors import InputError, NotFoundError, Problem, StoredGraphError
from gmark_rdf.kg.model import VISIBILITY_NAMES, EnrichedKG, Visibility
from gmark_rdf.qa.text import answer_nq1, answer_nq2, answer_nq3, answer_nq4
from gmark_rdf.rdf import iri
from gmark_rdf.rdf.sparql import double, load_query, with_values
from gmark_rdf.rdf.store import SceneStore
from gmark_rdf.scene.model import CLASSES

TASKS: Final = ("q1", "q2", "q3", "q4")
QUERY_FILES: Final = {
    "q1": "q1_visible",
    "q2": "q2_occluders",
    "q3": "q3_invisible",
    "q4": "q4_aware",
}
_SENTENCES: Final = {"q1": answer_nq1, "q2": answer_nq2, "q3": answer_nq3, "q4": answer_nq4}
_TOP_K = 3
VISIBILITY_RULES: Final = ("observed", "line-of-sight")
OCCLUDER_RULES: Final = ("hidden", "nearest-unobstructed")


@dataclass(frozen=True, slots=True, kw_only=True)
class RetrievalConfig:
    radius_m: float = 10.0  # notable: within this of the planned path (V2V-GoT uses 10 m)
    min_confidence: float = 0.3  # hypotheses below this are not reported
    # Q1/Q3 "visible to the asker": "observed" (vis(h, asker) = visible) or "line-of-sight"
    # (also in its sensor range with a clear line of sight: sensor coverage, V2V-GoT's meaning)
    visibility: str = "observed"
    # Q2: "hidden" (the boxes that shadow hypotheses the asker cannot see) or
    # "nearest-unobstructed" (V2V-GoT's greedy sweep: the nearest boxes nothing shadows)
    occluders: str = "hidden"
    occluder_min_distance_m: float = 3.0  # nearest-unobstructed skips the asker's own body

    def __post_init__(self) -> None:
        if not self.radius_m > 0:
            raise ValueError("radius_m must be > 0")
        if not 0.0 <= self.min_confidence <= 1.0:
            raise ValueError("min_confidence must be in [0, 1]")
        if self.visibility not in VISIBILITY_RULES:
            raise ValueError(f"visibility must be one of {VISIBILITY_RULES}")
        if self.occluders not in OCCLUDER_RULES:
            raise ValueError(f"occluders must be one of {OCCLUDER_RULES}")


_DEFAULT_RETRIEVAL: Final = RetrievalConfig()
# Plain ints of the visibility codes: comparing numpy integers to IntEnum members is slow.
_VISIBLE, _OCCLUDED, _UNCERTAIN = (
    int(Visibility.VISIBLE),
    int(Visibility.OCCLUDED),
    int(Visibility.UNCERTAIN),
)


@dataclass(frozen=True, slots=True, kw_only=True)
class AnswerObject:
    """One object of an answer, traceable to its hypothesis, detections and CAVs."""

    iri: str
    kind: str  # "hypothesis" or "agent" (a CAV's own body, possible for Q2 occluders)
    x_m: float
    y_m: float
    cls: str
    visibility: str | None  # vis(h, asker) for hypotheses
    supporting_agents: tuple[str, ...]
    supporting_observations: tuple[str, ...]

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
        }


@dataclass(frozen=True, slots=True, kw_only=True)
class Answer:
    task: str
    scene_id: str
    asker_id: str
    objects: tuple[AnswerObject, ...]
    sentence: str
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "task": self.task,
            "scene_id": self.scene_id,
            "asker": self.asker_id,
            "answer": self.sentence,
            "objects": [o.to_dict() for o in self.objects],
        }


def check_task(task: str) -> str:
    t = task.lower()
    if t not in TASKS:
        raise InputError(
            f"unknown retrieval task {task!r}",
            [Problem(pointer="/task", found=repr(task), expected="one of " + ", ".join(TASKS))],
        )
    return t


def _sentence(task: str, objects: tuple[AnswerObject, ...]) -> str:
    return _SENTENCES[task]([(o.x_m, o.y_m) for o in objects])


# ---------------------------------------------------------------- in-memory path


def answer_from_kg(
    kg: EnrichedKG, task: str, asker_id: str | None = None, cfg: RetrievalConfig | None = None
) -> Answer:
    """Answer ``task`` for ``asker_id`` (default: the ego) from the in-memory KG."""
    return answer_all_from_kg(kg, asker_id, (task,), cfg)[0]


def answer_all_from_kg(
    kg: EnrichedKG,
    asker_id: str | None = None,
    tasks: tuple[str, ...] = TASKS,
    cfg: RetrievalConfig | None = None,
) -> list[Answer]:
    """Answer several tasks for one asker; Q1/Q3 reuse the Q4 list they partition."""
    checked = tuple(check_task(t) for t in tasks)
    cfg = cfg or _DEFAULT_RETRIEVAL
    asker_id = asker_id or kg.scene.ego.agent_id
    a = _asker_index(kg, asker_id)
    notable = _notable(kg, a, cfg) if set(checked) & {"q1", "q3", "q4"} else []
    visible = {k for k in notable if _seen(kg, k, a, cfg)}
    picks = {
        "q1": lambda: [k for k in notable if k in visible],
        "q2": lambda: _occluders(kg, a, cfg),
        "q3": lambda: [k for k in notable if k not in visible],
        "q4": lambda: notable,
    }
    made: dict[int, AnswerObject] = {}  # Q1/Q3 objects are Q4's: each is made once

    def kg_object(label: int) -> AnswerObject:
        if label not in made:
            made[label] = _kg_object(kg, label, a)
        return made[label]

    answers = []
    for task in checked:
        objects = tuple(kg_object(k) for k in picks[task]())
        answers.append(
            Answer(
                task=task,
                scene_id=kg.scene.scene_id,
                asker_id=asker_id,
                objects=objects,
                sentence=_sentence(task, objects),
            )
        )
    return answers


def _seen(kg: EnrichedKG, k: int, a: int, cfg: RetrievalConfig) -> bool:
    """Does the asker see hypothesis k, under the configured visibility rule?"""
    vis = int(kg.visibility[k, a])
    if vis == _VISIBLE:
        return True
    return bool(
        cfg.visibility == "line-of-sight"
        and vis == _UNCERTAIN
        and kg.distance_m[k, a] <= kg.agents[a].sensor_range_m
    )


def _asker_index(kg: EnrichedKG, asker_id: str) -> int:
    try:
        return kg.agent_index(asker_id)
    except KeyError:
        ids = [ag.agent_id for ag in kg.agents]
        raise InputError(
            f"no agent {asker_id!r} in scene {kg.scene.scene_id!r}",
            [Problem(pointer="/asker", found=repr(asker_id), expected="one of " + ", ".join(ids))],
        ) from None


def _notable(kg: EnrichedKG, a: int, cfg: RetrievalConfig) -> list[int]:
    h = kg.hypotheses
    d = kg.path_distance_m[:, a]
    ok = (
        (d < cfg.radius_m)
        & (kg.longitudinal_m[:, a] >= 0)
        & ~kg.coincides[:, a]
        & (h.confidence >= cfg.min_confidence)
    )
    cand = ok.nonzero()[0].tolist()
    if not cand:
        return []
    dist = d.tolist()
    # ties are broken as the SPARQL head does: by IRI, i.e. by hypothesis id within one scene
    top = sorted(cand, key=lambda k: (dist[k], iri.hyp_id(k)))[:_TOP_K]
    r2 = [x * x + y * y for x, y in h.xy[top].tolist()]
    chosen = sorted(zip(top, r2, strict=True), key=lambda c: (c[1], iri.hyp_id(c[0])))
    return [c[0] for c in chosen]


def _occluders(kg: EnrichedKG, a: int, cfg: RetrievalConfig) -> list[int]:
    """Occluder labels (hypothesis index, or -2-k for agent k) nearest to the asker first."""
    if cfg.occluders == "nearest-unobstructed":
        d = kg.distance_m[:, a]
        ok = (
            (kg.visibility[:, a] != _OCCLUDED)
            & (d >= cfg.occluder_min_distance_m)
            & (kg.hypotheses.confidence >= cfg.min_confidence)
        )
        dist = d.tolist()
        return sorted(ok.nonzero()[0].tolist(), key=lambda k: (dist[k], iri.hyp_id(k)))[:_TOP_K]
    hidden = (kg.visibility[:, a] == _OCCLUDED) & (kg.hypotheses.confidence >= cfg.min_confidence)
    labels = set(kg.occluder[hidden, a].tolist())
    if not labels:
        return []
    px, py = kg.agents[a].pose.x_m, kg.agents[a].pose.y_m
    sid = kg.scene.scene_id

    def key(label: int) -> tuple[float, str]:
        (x, y), node = _label_xy_iri(kg, label, sid)
        return ((x - px) ** 2 + (y - py) ** 2, node)

    return sorted(sorted(labels), key=key)[:_TOP_K]


def _label_xy_iri(kg: EnrichedKG, label: int, sid: str) -> tuple[tuple[float, float], str]:
    if label >= 0:
        x, y = kg.hypotheses.xy[label].tolist()
        return (x, y), iri.hypothesis_iri(sid, iri.hyp_id(label))
    agent = kg.agents[-2 - label]
    return (agent.pose.x_m, agent.pose.y_m), iri.agent_iri(sid, agent.agent_id)


def _kg_object(kg: EnrichedKG, label: int, a: int) -> AnswerObject:
    sid = kg.scene.scene_id
    (x, y), node = _label_xy_iri(kg, label, sid)
    if label < 0:
        agent = kg.agents[-2 - label]
        return AnswerObject(
            iri=node,
            kind="agent",
            x_m=x,
            y_m=y,
            cls="car",
            visibility=None,
            supporting_agents=(agent.agent_id,),
            supporting_observations=(),
        )
    ev = kg.evidence
    members = sorted(kg.hypotheses.support[label], key=lambda m: ev.observations[m].obs_id)
    return AnswerObject(
        iri=node,
        kind="hypothesis",
        x_m=x,
        y_m=y,
        cls=CLASSES[int(kg.hypotheses.class_index[label])],
        visibility=VISIBILITY_NAMES[int(kg.visibility[label, a])],
        supporting_agents=tuple(sorted({ev.observations[m].agent_id for m in members})),
        supporting_observations=tuple(ev.observations[m].obs_id for m in members),
    )


# ---------------------------------------------------------------- SPARQL path

_VIS_NAMES: Final = {
    f"https://w3id.org/gmark/ns#{t}": n
    for t, n in zip(("Visible", "Occluded", "Uncertain"), VISIBILITY_NAMES, strict=True)
}
_CLASS_NAMES: Final = {f"https://w3id.org/gmark/ns#{c.capitalize()}": c for c in CLASSES}


def answer_from_store(
    store: SceneStore, scene_id: str, task: str, asker_id: str, cfg: RetrievalConfig | None = None
) -> Answer:
    """Answer ``task`` for ``asker_id`` by the SPARQL head over the stored scene graph."""
    return answer_all_from_store(store, scene_id, asker_id, (task,), cfg)[0]


def answer_all_from_store(
    store: SceneStore,
    scene_id: str,
    asker_id: str,
    tasks: tuple[str, ...] = TASKS,
    cfg: RetrievalConfig | None = None,
) -> list[Answer]:
    """Answer several tasks for one asker; the provenance lookups are shared between them."""
    checked = tuple(check_task(t) for t in tasks)
    cfg = cfg or RetrievalConfig()
    if not store.has_scene(scene_id):
        raise NotFoundError(f"no scene {scene_id!r} in the store")
    graph = ox.NamedNode(iri.scene_graph_iri(scene_id))
    asker = ox.NamedNode(iri.agent_iri(scene_id, asker_id))
    rows_of: dict[str, list[dict[str, Any]]] = {}
    if "q4" in checked and {"q1", "q3"} & set(checked):
        _task_rows(store, "q4", graph, asker, cfg, rows_of)  # Q1 and Q3 partition it
    rows_by_task = {t: _task_rows(store, t, graph, asker, cfg, rows_of) for t in checked}
    if not any(rows_by_task.values()):
        _check_asker(store, graph, asker, scene_id, asker_id)  # nothing found: is it a CAV here?
    found = {r["o"] if t == "q2" else r["h"] for t, rows in rows_by_task.items() for r in rows}
    support = _support(store, graph, found)
    answers = []
    for task in checked:
        try:  # the rows come from a graph SPARQL updates may have changed
            objects = tuple(
                _store_object(r["o"] if task == "q2" else r["h"], r, support)
                for r in rows_by_task[task]
            )
            sentence = _sentence(task, objects)
        except (ValueError, KeyError) as exc:  # a literal the model does not allow (NaN, text)
            raise StoredGraphError(
                f"the stored graph of scene {scene_id!r} does not follow the gmark model "
                f"({type(exc).__name__}: {exc}); GET /kg/{scene_id}/validation says what "
                "is wrong") from exc
        answers.append(
            Answer(task=task, scene_id=scene_id, asker_id=asker_id, objects=objects,
                   sentence=sentence)
        )
    return answers


def _task_rows(
    store: SceneStore,
    task: str,
    graph: ox.NamedNode,
    asker: ox.NamedNode,
    cfg: RetrievalConfig,
    rows_of: dict[str, list[dict[str, Any]]],
) -> list[dict[str, Any]]:
    """Rows of ``queries/<task>.rq``; Q1 and Q3 partition Q4's rows when those are at hand."""
    if task in rows_of:
        return rows_of[task]
    if task in ("q1", "q3") and "q4" in rows_of:
        keep_seen = task == "q1"
        return [r for r in rows_of["q4"] if (r["seen"].value == "true") == keep_seen]
    bindings: dict[str, Any] = {
        "scene": graph,
        "asker": asker,
        "minConfidence": double(cfg.min_confidence),
    }
    name = QUERY_FILES[task]
    if task != "q2":
        bindings["radius"] = double(cfg.radius_m)
        bindings["lineOfSight"] = ox.Literal(cfg.visibility == "line-of-sight")
    elif cfg.occluders == "nearest-unobstructed":
        name = "q2_nearest_unobstructed"
        bindings["minDistance"] = double(cfg.occluder_min_distance_m)
    rows_of[task] = store.select(load_query(name), bindings)
    return rows_of[task]


def _check_asker(
    store: SceneStore, graph: ox.NamedNode, asker: ox.NamedNode, scene_id: str, asker_id: str
) -> None:
    known = store.select(
        "SELECT ?a ?scene WHERE { GRAPH ?scene { "
        "?scene <https://w3id.org/gmark/ns#hasAgent> ?a } }",
        {"scene": graph},
    )
    if not known:
        raise NotFoundError(f"scene {scene_id!r} has no CAVs in the store: its graph is not a "
                            "gmark scene graph")
    if all(r["a"] != asker for r in known):
        ids = sorted(unquote(r["a"].value.rsplit("/", 1)[-1]) for r in known)
        raise InputError(
            f"no agent {asker_id!r} in scene {scene_id!r}",
            [Problem(pointer="/asker", found=repr(asker_id), expected="one of " + ", ".join(ids))],
        )


def _store_object(
    node: ox.NamedNode,
    row: dict[str, Any],
    support: dict[str, tuple[str, list[tuple[str, str]]]],
) -> AnswerObject:
    x, y = float(row["x"].value), float(row["y"].value)
    info = support.get(node.value)
    if info is None:  # a CAV's own body (a Q2 occluder)
        return AnswerObject(
            iri=node.value,
            kind="agent",
            x_m=x,
            y_m=y,
            cls="car",
            visibility=None,
            supporting_agents=(unquote(node.value.rsplit("/", 1)[-1]),),
            supporting_observations=(),
        )
    cls, obs = info
    return AnswerObject(
        iri=node.value,
        kind="hypothesis",
        x_m=x,
        y_m=y,
        cls=cls,
        visibility=_VIS_NAMES[row["vis"].value] if row.get("vis") is not None else None,
        supporting_agents=tuple(sorted({agent for _, agent in obs})),
        supporting_observations=tuple(sorted(o for o, _ in obs)),
    )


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
