"""What the routes call: ingest, read, validate, answer and trace, over any ``SceneStore``.

Routes stay thin (convert, call one of these, convert back); all SPARQL text the service runs
itself lives here or in ``queries/*.rq``, with values bound as typed terms, never formatted in.
"""

from __future__ import annotations

import json
import threading
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import pyoxigraph as ox
from starlette.concurrency import run_in_threadpool

from gmark_rdf.errors import (
    NO_EGO,
    InputError,
    MediaTypeError,
    NotFoundError,
    Problem,
    reading_stored_graph,
    stored_graph_error,
)
from gmark_rdf.heads.answers import TASKS as ANSWER_TASKS
from gmark_rdf.heads.answers import answer_stored, heads_config
from gmark_rdf.heads.chain import HeadsConfig
from gmark_rdf.pipeline import SceneGraph, build_scene_graph
from gmark_rdf.rdf import iri
from gmark_rdf.rdf.materialize import SceneText
from gmark_rdf.rdf.shacl import Engine, Level, ValidationReport, validate_quads, validate_text
from gmark_rdf.rdf.sparql import load_query
from gmark_rdf.rdf.store import SceneStore, serialize_quads
from gmark_rdf.service.workers import IngestWorkers

GMARK: Final = "https://w3id.org/gmark/ns#"
RDF_TYPE: Final = "http://www.w3.org/1999/02/22-rdf-syntax-ns#type"
_EGO_QUERY: Final = (
    "PREFIX gmark: <https://w3id.org/gmark/ns#>\n"
    "SELECT ?id ?scene WHERE { GRAPH ?scene { ?scene gmark:hasAgent ?a . "
    "?a a gmark:EgoVehicle ; gmark:agentId ?id } }")
_HYP_PROPERTIES: Final = "SELECT ?p ?o ?scene ?h WHERE { GRAPH ?scene { ?h ?p ?o } }"
_TRACE_SKIP: Final = {"http://www.w3.org/ns/prov#wasDerivedFrom", GMARK + "hasPerspective"}


class ValidationFailedError(InputError):
    """A scene built but broke the SHACL shapes; it was not stored."""

    def __init__(self, scene_id: str, report: dict[str, Any]) -> None:
        violations = report["violations"]
        super().__init__(
            f"scene {scene_id!r} does not conform to the {report['level']} shapes "
            f"({len(violations)} violations); it was not stored",
            [Problem(pointer="/", found=v["message"], expected=f"conformance to {v['shape']}")
             for v in violations[:50]])
        self.report = report


def validate_timed(sg: SceneGraph, level: Level, engine: str) -> tuple[dict[str, Any], float]:
    """SHACL report (as a dict) of a built scene and its time (ms)."""
    t0 = time.perf_counter()
    report = validate_text(sg.text, level, engine=engine)
    return report.to_dict(), (time.perf_counter() - t0) * 1e3


@dataclass(frozen=True, slots=True, kw_only=True)
class PreparedScene:
    """A scene built (and validated) for storing: what ingest needs of it; picklable, so it
    can be prepared in a worker process while this one serves requests and owns the store."""

    scene_id: str
    agent_ids: tuple[str, ...]
    ego_id: str
    text: SceneText
    counts: dict[str, int]
    timings_ms: dict[str, float]
    report: dict[str, Any] | None  # the SHACL report when validated


def prepare_scene(raw: Any, validate: bool, level: Level, engine: str,
                  messages: bool = False) -> PreparedScene:
    """Parse, build, materialize and (``validate``) check one scene JSON (``messages``: a V2X
    message set, decoded into one); raises :class:`InputError` for a scene that breaks the
    contract or a message that is refused — before anything is stored."""
    try:
        if messages:
            from gmark_rdf.comm.envelope import message_set_bytes_to_scene

            sg = build_scene_graph(message_set_bytes_to_scene(raw))
        else:
            sg = build_scene_graph(raw)
    except InputError as exc:
        mixed = content_type_mix_up(raw, messages)
        if mixed is not None:
            raise mixed from exc
        raise
    timings = dict(sg.timings_ms)
    report = None
    if validate:
        report, timings["validate_ms"] = validate_timed(sg, level, engine)
    return PreparedScene(scene_id=sg.scene.scene_id,
                         agent_ids=tuple(a.agent_id for a in sg.scene.agents),
                         ego_id=sg.scene.ego.agent_id, text=sg.text, counts=sg.counts(),
                         timings_ms=timings, report=report)


def content_type_mix_up(body: Any, messages: bool) -> MediaTypeError | None:
    """The refusal of a body that evidently is the other format than its Content-Type says
    (``comm.envelope.body_kind``), else None; asked only once the body was refused, so a good
    body is decoded once."""
    from gmark_rdf.comm.envelope import MEDIA_TYPE, body_kind

    try:
        doc = json.loads(body) if isinstance(body, bytes | str) else body
    except (ValueError, RecursionError):  # RecursionError: nested past the decoder's depth
        return None
    kind = body_kind(doc)
    if kind == ("scene" if messages else "messages"):
        looks, send, file = (("scene JSON", "application/json", "scene.json") if messages
                             else ("message set", MEDIA_TYPE, "set.json"))
        shape = ("agents and no frames" if messages
                 else "format 'gmark-v2x-set'" if doc.get("format") else "frames and no agents")
        return MediaTypeError(
            f"this looks like a {looks} (it has {shape}), sent as "
            f"{MEDIA_TYPE if messages else 'application/json'}; send it with Content-Type: "
            f"{send} (curl: -H 'Content-Type: {send}' --data-binary @{file})",
            [Problem(pointer="/", found=f"a {looks} sent as "
                     f"{MEDIA_TYPE if messages else 'application/json'}",
                     expected=f"Content-Type: application/json for a scene JSON, {MEDIA_TYPE} "
                              "for a message set (gmark msg encode)")])
    return None


def warm_up(level: Level, engine: str) -> None:
    """Build and validate a small scene: imports, compiled shapes and caches in place before a
    worker process's first real scene."""
    from gmark_rdf.scene.random import random_scene

    prepare_scene(random_scene(0, 2, 4), True, level, engine)


@dataclass(frozen=True, slots=True, kw_only=True)
class IngestOptions:
    validate: bool = True
    level: Level = "core"
    tasks: tuple[str, ...] = ()  # answered once stored, as GET /kg/{id}/answers/{task} does:
    asker: str | None = None  # for this asker (default the ego),
    semantics: str = "corrected"  # under these answer semantics,
    heads: str | None = None  # with these heads (None: learned when installed, else rules)
    trust: bool = True  # the answers leave out hypotheses that conflict with the ego's free space
    messages: bool = False  # the body is a V2X message set (application/vnd.gmark.v2x+json)


def parse_tasks(text: str | None) -> tuple[str, ...]:
    """``"q1,q5"`` → ``("q1", "q5")``; ``"all"`` → every task (Q1–Q9); unknown names are an
    input error."""
    if not text:
        return ()
    names = [t.strip().lower() for t in text.split(",") if t.strip()]
    if names == ["all"]:
        return ANSWER_TASKS
    bad = [n for n in names if n not in ANSWER_TASKS]
    if bad:
        raise InputError(f"unknown task(s) {', '.join(bad)}", [Problem(
            pointer="/answers", found=text,
            expected="comma-separated " + ", ".join(ANSWER_TASKS) + ", or all")])
    return tuple(dict.fromkeys(names))


class GroupFlusher:
    """Group commit: every caller returns only after a flush that *started* after its call,
    and callers that arrive while a flush runs share the next one (one flush per group)."""

    def __init__(self, flush: Callable[[], None]) -> None:
        self._flush = flush
        self._cond = threading.Condition()
        self._started = 0
        self._done = 0
        self._flushing = False
        self.flushes = 0

    def wait_durable(self) -> None:
        with self._cond:
            need = self._started + 1
            while self._done < need:
                if self._flushing:
                    self._cond.wait()
                    continue
                self._flushing = True
                self._started += 1
                gen = self._started
                ok = False
                self._cond.release()
                try:
                    self._flush()
                    ok = True
                finally:
                    self._cond.acquire()
                    self._flushing = False
                    if ok:
                        self._done = gen
                        self.flushes += 1
                    self._cond.notify_all()


class SceneService:
    """The service's operations on one store. Writes to one scene id are serialized (striped
    locks), writes to different scenes run in parallel; with a ``flush`` function, a write is
    acknowledged only after a (grouped) flush covering it. Ingest validation runs with
    ``validation_engine`` (see :mod:`gmark_rdf.rdf.shacl`; resolve ``"auto"`` before)."""

    def __init__(self, store: SceneStore, flush: Callable[[], None] | None = None,
                 ingest_workers: IngestWorkers | None = None, *,
                 validation_engine: Engine = "pyshacl", models_dir: Path | None = None) -> None:
        self.store = store
        self.validation_engine: Engine = validation_engine
        self.models_dir = models_dir  # the learned heads' model files (None: the shipped ones)
        self._ingest_workers = ingest_workers
        self._flusher = GroupFlusher(flush) if flush is not None else None
        self._write_locks = tuple(threading.Lock() for _ in range(64))
        self.ingest_counts: dict[str, int] = {"stored": 0, "replaced": 0, "invalid": 0,
                                              "rejected": 0}
        self._counts_lock = threading.Lock()

    def _lock_for(self, scene_id: str) -> threading.Lock:
        return self._write_locks[zlib.crc32(scene_id.encode()) % len(self._write_locks)]

    @property
    def flushes(self) -> int:
        """Group-commit flushes so far (0 without a flush function)."""
        return self._flusher.flushes if self._flusher is not None else 0

    def wait_durable(self) -> None:
        """Return once everything written before this call is flushed to disk."""
        if self._flusher is not None:
            self._flusher.wait_durable()

    def _count(self, key: str) -> None:
        with self._counts_lock:
            self.ingest_counts[key] += 1

    # -- writes
    def ingest(self, raw: Any, opts: IngestOptions) -> dict[str, Any]:
        """Build, validate, store (durably), then answer; raises before anything is stored."""
        t0 = time.perf_counter()
        cfg = self.heads_for(opts)
        try:
            prepared = prepare_scene(raw, opts.validate, opts.level, self.validation_engine,
                                     opts.messages)
        except InputError:
            self._count("rejected")
            raise
        return self.store_prepared(prepared, opts, t0, cfg)

    async def ingest_async(self, raw: Any, opts: IngestOptions) -> dict[str, Any]:
        """:meth:`ingest` for an event loop: the scene is built in an ingest worker process
        when there are any (else in a thread), and only the store step runs in a thread (a
        remote store does network I/O)."""
        t0 = time.perf_counter()
        cfg = self.heads_for(opts)
        args = (raw, opts.validate, opts.level, self.validation_engine, opts.messages)
        try:
            if self._ingest_workers is None:
                prepared = await run_in_threadpool(prepare_scene, *args)
            else:
                prepared = await self._ingest_workers.run(prepare_scene, *args)
        except InputError:
            self._count("rejected")
            raise
        return await run_in_threadpool(self.store_prepared, prepared, opts, t0, cfg)

    def heads_for(self, opts: IngestOptions) -> HeadsConfig | None:
        """The heads the ingest's answers use (None: no answers asked), chosen before anything
        is stored so that unusable models refuse the request whole."""
        return self.heads_config(opts.semantics, opts.heads, opts.trust) if opts.tasks else None

    def store_prepared(self, prepared: PreparedScene, opts: IngestOptions, t0: float,
                       cfg: HeadsConfig | None = None) -> dict[str, Any]:
        """Check, store (durably) and answer (with ``cfg``, :meth:`heads_for`) a prepared scene
        (the second half of ingest)."""
        timings = dict(prepared.timings_ms)
        validation: dict[str, Any] | None = None
        report = prepared.report
        if report is not None:
            if not report["conforms"]:
                self._count("invalid")
                raise ValidationFailedError(prepared.scene_id, report)
            validation = {"conforms": True, "level": report["level"], "violation_count": 0,
                          "engine": self.validation_engine}
        sid = prepared.scene_id
        asker = opts.asker or prepared.ego_id
        if opts.asker is not None and opts.asker not in prepared.agent_ids:
            raise InputError(f"no agent {opts.asker!r} in scene {sid!r}", [Problem(
                pointer="/asker", found=repr(opts.asker),
                expected="one of " + ", ".join(prepared.agent_ids))])
        t1 = time.perf_counter()
        with self._lock_for(sid):
            replaced = self.store.has_scene(sid)
            triples = self.store.put_scene(sid, prepared.text)
        self.wait_durable()
        timings["store_ms"] = (time.perf_counter() - t1) * 1e3
        self._count("replaced" if replaced else "stored")
        answers = ([a.to_dict() for a in answer_stored(self.store, sid, asker, opts.tasks, cfg)]
                   if cfg is not None else [])
        timings["total_ms"] = (time.perf_counter() - t0) * 1e3
        return {"scene_id": sid, "graph": iri.scene_graph_iri(sid), "replaced": replaced,
                "counts": {**prepared.counts, "triples": triples}, "timings_ms": timings,
                "validation": validation, "answers": answers,
                "heads": cfg.heads if cfg is not None else None}

    def delete(self, scene_id: str) -> None:
        with self._lock_for(scene_id):
            deleted = self.store.delete_scene(scene_id)
        if not deleted:
            raise NotFoundError(f"no scene {scene_id!r} in the store")
        self.wait_durable()

    # -- reads
    def ping(self) -> None:
        """Raise :class:`StoreUnavailableError` unless the store answers."""
        ping = getattr(self.store, "ping", None)
        if ping is not None:
            ping()
        else:
            self.store.has_scene("healthz")

    def require(self, scene_id: str) -> None:
        if not self.store.has_scene(scene_id):
            raise NotFoundError(f"no scene {scene_id!r} in the store (POST it to /kg first)")

    def list_scenes(self, offset: int, limit: int) -> dict[str, Any]:
        ids = self.store.scene_ids()
        return {"total": len(ids), "offset": offset, "limit": limit,
                "scenes": ids[offset:offset + limit]}

    def graph(self, scene_id: str, fmt: str) -> bytes:
        quads = self.store.scene_quads(scene_id)
        if not quads:
            raise NotFoundError(f"no scene {scene_id!r} in the store")
        return serialize_quads(quads, fmt)

    def validate(self, scene_id: str, level: Level) -> ValidationReport:
        quads = self.store.scene_quads(scene_id)
        if not quads:
            raise NotFoundError(f"no scene {scene_id!r} in the store")
        return validate_quads(quads, level)

    def ego_id(self, scene_id: str) -> str:
        rows = self.store.select(_EGO_QUERY, {"scene": ox.NamedNode(iri.scene_graph_iri(scene_id))})
        if not rows:
            self.require(scene_id)
            raise stored_graph_error(scene_id, NO_EGO)
        return str(rows[0]["id"].value)

    def heads_config(self, semantics: str = "corrected", heads: str | None = None,
                     trust: bool = True) -> HeadsConfig:
        """The heads every answer of the service uses (GET answers and ``POST /kg?answers=``):
        ``heads`` (None: learned when this service's models folder holds the file for
        ``semantics``, else rules), with or without the KG's ``trust``."""
        return heads_config(semantics, heads, self.models_dir, trust)

    def answer(self, scene_id: str, task: str, asker: str | None,
               semantics: str = "corrected", heads: str | None = None,
               trust: bool = True) -> dict[str, Any]:
        """Answer one of Q1–Q9 for ``asker`` (default: the ego) from the stored graph alone
        (``heads.answers.answer_stored``)."""
        t = task.lower()
        if t not in ANSWER_TASKS:
            raise NotFoundError(f"no task {task!r}; tasks: {', '.join(ANSWER_TASKS)}")
        self.require(scene_id)
        cfg = self.heads_config(semantics, heads, trust)
        who = asker or self.ego_id(scene_id)
        return answer_stored(self.store, scene_id, who, (t,), cfg)[0].to_dict()

    def trace(self, scene_id: str, hyp_id: str) -> dict[str, Any]:
        """Provenance trace of one hypothesis: support, agents, per-agent visibility, scores."""
        graph = ox.NamedNode(iri.scene_graph_iri(scene_id))
        h = ox.NamedNode(iri.hypothesis_iri(scene_id, hyp_id))
        props = self.store.select(_HYP_PROPERTIES, {"scene": graph, "h": h})
        if not props:
            self.require(scene_id)
            raise NotFoundError(f"no hypothesis {hyp_id!r} in scene {scene_id!r}")
        with reading_stored_graph(scene_id):
            return self._trace(scene_id, hyp_id, graph, h, props)

    def _trace(
        self, scene_id: str, hyp_id: str, graph: ox.NamedNode, h: ox.NamedNode, props: list[Any]
    ) -> dict[str, Any]:
        types: list[str] = []
        values: dict[str, Any] = {}
        relations: list[dict[str, str]] = []
        for r in props:
            p, o = r["p"].value, r["o"]
            if p == RDF_TYPE:
                types.append(_local(o.value))
            elif p in _TRACE_SKIP:
                continue
            elif isinstance(o, ox.Literal):
                values[_local(p)] = _literal(o)
            else:
                relations.append({"predicate": _local(p), "object": o.value})
        observations: dict[str, dict[str, Any]] = {}
        visibility: dict[str, dict[str, Any]] = {}
        for r in self.store.select(load_query("trace_hypothesis"), {"scene": graph, "h": h}):
            observations[r["obs"].value] = {
                "iri": r["obs"].value, "obs_id": r["obsId"].value,
                "confidence": float(r["obsConf"].value), "agent": r["agentId"].value}
            occ = r["occluder"]
            visibility[r["viewAgentId"].value] = {
                "visibility": _local(r["vis"].value).lower(),
                "occluded_by": occ.value if occ is not None else None}
        obs = sorted(observations.values(), key=lambda o: o["obs_id"])
        return {
            "scene_id": scene_id, "hypothesis": h.value, "id": hyp_id, "types": sorted(types),
            "class": _local(str(next((x["object"] for x in relations
                                      if x["predicate"] == "objectClass"), ""))).lower() or None,
            "confidence": values.get("confidence"), "uncertainty": values.get("uncertainty"),
            "disagreement": values.get("disagreement"), "trust": values.get("trust"),
            "conflicts_with_ego_free_space": any(
                x["predicate"] == "conflictsWithEgoFreeSpace" for x in relations),
            "supporting_agents": sorted({o["agent"] for o in obs}),
            "observations": obs, "visibility": dict(sorted(visibility.items())),
            "properties": dict(sorted(values.items())),
            "relations": sorted(relations, key=lambda x: (x["predicate"], x["object"])),
        }


def _local(value: str) -> str:
    return value.rsplit("#", 1)[-1] if "#" in value else value.rsplit("/", 1)[-1]


def _literal(o: ox.Literal) -> Any:
    dt = o.datatype.value.rsplit("#", 1)[-1]
    if dt in ("double", "float", "decimal"):
        return float(o.value)
    if dt in ("integer", "int", "long"):
        return int(o.value)
    if dt == "boolean":
        return o.value in ("true", "1")
    return o.value
