"""Q1–Q9 for one asker of a KG: the nine V2V-GoT-QA questions written from the scene's own state,
answered in graph-of-thoughts order by the heads, every answer traced back to the KG.

    TASKS                                     q1 … q9
    other_cav(table) -> CavState | None       "the other CAV" of the asker's NQ6 question
    scene_questions(table) -> {node: text}    the nine questions (NQ6 with its context phrase)
    answer_tasks(kg, asker_id, tasks, cfg) -> [Answer]
    answer_stored(store, scene_id, asker_id, tasks, cfg) -> [Answer]   from a stored graph alone
    heads_config(semantics, heads, models_dir, trust) -> HeadsConfig   the heads the service
                                              and ``gmark answer`` run (rules, or installed models)

The questions (``qa.text``) are the benchmark's, stated from the scene:

* the asker is ``CAV_EGO`` for the ego and ``CAV_1`` for any partner (the benchmark's two
  names), at its pose;
* TE6, the plan the questions state: its planned trajectory at 0.5, 1.0, …, 3.0 s (resampled
  from the step it was shared at, linear from its location, the last waypoint held; its
  location six times without a plan) — ``heads.motion.compute_plan_waypoints``;
* NQ6's context names *the other CAV* with its location and TE6: for the ego, the partner whose
  agent id sorts first (CAV_1 — the CAV the official Q2 viewpoint is); for a partner, the ego.
  With the ego alone there is no other CAV: NQ6 answers the empty text and NQ7 sees none.

The evidence is the KG as it is (``MethodView(with_cav_bodies(table_from_kg(kg, asker)), kg)``,
the other CAVs' body rows after the hypotheses, as in every method's table): ``gmark bench
run`` rebuilds it with the location and plan each question states, rounded to 0.1 m; here they
are the scene's own. ``heads.chain.answer_chain`` rebuilds every later question's context from
the *predicted* parents, so Q5 answers Q1–Q4 first. Each answer's structure is read from the
heads' own sentences (numbers at 0.1 m, the answers' precision) and its objects are matched back
to the table's rows the way the heads match them (``heads.motion``: another CAV within
``cav_match_m``, the nearest row within ``row_match_m``):

* q1–q4: the hypotheses of the answer rows (``heads.chain.retrieval_rows``), as
  ``heads.retrieval`` reports them;
* q5/q7: each object also carries ``future`` ([x, y] at 3 s), ``action`` (its name) and
  ``action_index``; ``iri`` is the row its location names — a hypothesis, or another CAV's
  body (``kind`` ``agent``, the CAV's IRI) — and None when no row is within ``row_match_m``
  (``kind`` ``location``); ``located_at_agent`` the CAV it is;
* q6: ``other_cav`` (agent id), ``notable``, its ``future``, ``action`` and ``action_index``;
  the CAV is the answer's one object (kind ``agent``);
* q8: ``speed`` and ``steering``, each ``{name, index}`` (``qa.text`` vocabularies);
* q9: ``waypoints``, six [x, y] at 0.5 … 3.0 s.

From a store (``answer_stored``, the service and ``gmark answer``): Q1–Q4 by the rule heads by
SPARQL over the stored graph (``heads.retrieval``, the traceable path), every other answer from
the KG rebuilt from that graph (``rdf.reload.load_kg``): nothing but the graph is needed.

Heads (``heads_config``): ``rules``, or ``learned`` — the models of method ``gmark`` for the
answer semantics (``<models_dir>/gmark-<semantics>.json``, default the shipped folder,
``heads.learned.model_file``); unless asked, learned when that file is installed, else rules.
Learned heads without a usable file are a :class:`ModelsUnavailableError`. Trust
(``HeadsConfig.trust``, on unless ``trust=False``: ``--no-trust``, ``trust=false``): the rule
heads leave out the hypotheses that conflict with the ego's free space, the learned ones get the
trust ψ columns; every answer's ``trust`` says which applied.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any, Final

import numpy as np

from gmark_rdf.errors import ConfigError, InputError, ModelsUnavailableError, Problem
from gmark_rdf.heads.chain import HEAD_KINDS, HeadsConfig, answer_chain, retrieval_rows
from gmark_rdf.heads.learned.model_file import HeadModels, default_model_path, load_models
from gmark_rdf.heads.motion import (
    MotionConfig,
    compute_plan_waypoints,
    matching_cav,
    nearest_row,
    parse_nq6_sentence,
)
from gmark_rdf.heads.objects import (
    CavState,
    MethodView,
    ObjectTable,
    table_from_kg,
    with_cav_bodies,
)
from gmark_rdf.heads.retrieval import (
    SEMANTICS,
    Answer,
    AnswerObject,
    RetrievalConfig,
    answer_all_from_store,
    answer_points,
    asker_index,
    kg_object,
)
from gmark_rdf.heads.retrieval import TASKS as RETRIEVAL_TASKS
from gmark_rdf.kg.model import EnrichedKG
from gmark_rdf.qa import text as T
from gmark_rdf.rdf import iri
from gmark_rdf.rdf.reload import load_kg
from gmark_rdf.rdf.store import SceneStore

TASKS: Final = tuple(f"q{n}" for n in range(1, 10))
_NQ6_ACTION: Final = re.compile(
    r"is at \([^)]*\) (" + "|".join(map(re.escape, T.ACTION_CLASSES)) + r")\."
)


def check_tasks(tasks: Sequence[str]) -> tuple[str, ...]:
    """``tasks`` lower-cased and checked against ``TASKS`` (an input error names the bad one)."""
    out = []
    for task in tasks:
        t = task.lower()
        if t not in TASKS:
            raise InputError(f"unknown task {task!r}", [Problem(
                pointer="/task", found=repr(task), expected="one of " + ", ".join(TASKS))])
        out.append(t)
    return tuple(dict.fromkeys(out))


MODELS_METHOD: Final = "gmark"  # the KG method's models answer for the service and the CLI


def heads_config(
    semantics: str = "corrected",
    heads: str | None = None,
    models_dir: Path | None = None,
    trust: bool = True,
) -> HeadsConfig:
    """The heads to answer with (see the module docstring); bad values are input errors."""
    if semantics not in SEMANTICS:
        raise InputError(f"unknown answer semantics {semantics!r}", [Problem(
            pointer="/semantics", found=repr(semantics),
            expected="one of " + ", ".join(SEMANTICS))])
    if heads is not None and heads not in HEAD_KINDS:
        raise InputError(f"unknown heads {heads!r}", [Problem(
            pointer="/heads", found=repr(heads), expected="one of " + ", ".join(HEAD_KINDS))])
    retrieval = RetrievalConfig(semantics=semantics)
    path = default_model_path(MODELS_METHOD, semantics)
    if models_dir is not None:
        if heads != "rules" and not Path(models_dir).is_dir():  # e.g. removed since start-up
            raise ModelsUnavailableError(
                f"the models folder {models_dir} (GMARK_MODELS_DIR, --models) "
                f"{'is not a folder' if Path(models_dir).exists() else 'does not exist'}: "
                "point it at the folder `gmark train --out DIR` wrote, or ask for the rule "
                "heads (heads=rules, --heads rules)")
        path = Path(models_dir) / path.name
    if (heads or ("learned" if path.is_file() else "rules")) == "rules":
        return HeadsConfig(retrieval=retrieval, trust=trust)
    return HeadsConfig(retrieval=retrieval, heads="learned", models=load_installed(path, semantics),
                       trust=trust)


def load_installed(path: Path, semantics: str) -> HeadModels:
    """The model file at ``path`` (read once per version of the file)."""
    fix = (f"train them (`gmark train --bench DIR --method {MODELS_METHOD} --semantics "
           f"{semantics} --out MODELS`) and point the service (GMARK_MODELS_DIR) or `gmark "
           "answer --models` at MODELS, or ask for the rule heads (heads=rules, --heads rules)")
    try:
        stat = path.stat()
    except OSError:
        raise ModelsUnavailableError(
            f"the learned heads need the {MODELS_METHOD} method's models for {semantics} "
            f"semantics, {path}, which is not installed: {fix}") from None
    try:
        models = _load_models(str(path), stat.st_mtime_ns, stat.st_size)
    except ConfigError as exc:
        raise ModelsUnavailableError(f"{exc}; or ask for the rule heads (heads=rules, "
                                     "--heads rules)") from exc
    if (models.method, models.semantics) != (MODELS_METHOD, semantics):
        raise ModelsUnavailableError(
            f"{path} holds the {models.method} method's models for {models.semantics} "
            f"semantics, not {MODELS_METHOD}'s for {semantics}: {fix}")
    return models


@lru_cache(maxsize=8)
def _load_models(path: str, _mtime_ns: int, _size: int) -> HeadModels:
    return load_models(path)


def other_cav(table: ObjectTable) -> CavState | None:
    """The CAV the asker's NQ6 question is about (see the module docstring)."""
    if table.asker.role != "ego":
        return next((c for c in table.others if c.role == "ego"), None)
    partners = sorted((c for c in table.others if c.role != "ego"), key=lambda c: c.agent_id)
    return partners[0] if partners else None


def _name(cav: CavState) -> str:
    """The ``qa.text.CAV_NAMES`` key of a CAV: ``ego``, or ``1`` for every partner."""
    return "ego" if cav.role == "ego" else "1"


def scene_questions(table: ObjectTable) -> dict[int, str]:
    """The nine questions of ``table``'s asker without their chain contexts (NQ6 with the other
    CAV's phrase, which its context keeps)."""
    asker = table.asker
    te6 = T.format_trajectory(compute_plan_waypoints(asker))
    loc = (float(asker.xy[0]), float(asker.xy[1]))
    questions = {n: T.question_text(n, asker=_name(asker), location=loc, te6=te6)
                 for n in range(1, 10)}
    other = other_cav(table)
    if other is not None:
        questions[6] += T.CONTEXT_MARKER + T.CONTEXT_PHRASE_NQ6.format(
            name=T.CAV_NAMES[_name(other)],
            loc=T.format_point(float(other.xy[0]), float(other.xy[1])),
            te6=T.format_trajectory(compute_plan_waypoints(other)),
        )
    return questions


def answer_tasks(
    kg: EnrichedKG, asker_id: str, tasks: Sequence[str], cfg: HeadsConfig | None = None
) -> list[Answer]:
    """Answer ``tasks`` (of ``TASKS``) for ``asker_id`` from ``kg`` (see the module docstring);
    the chain runs up to the last task asked."""
    checked = check_tasks(tasks)
    cfg = cfg or HeadsConfig()
    a = asker_index(kg, asker_id)
    table = with_cav_bodies(table_from_kg(kg, asker_id))
    view = MethodView(table=table, kg=kg)
    questions = scene_questions(table)
    top = max((int(t[1:]) for t in checked), default=0)
    caches: dict[int, dict[str, object]] = {}
    asked = answer_chain({n: questions[n] for n in range(1, top + 1)}, lambda _q: view, cfg,
                         caches)
    shape = _Shape(kg=kg, a=a, table=table, motion=cfg.motion)
    out = []
    for task in checked:
        node = int(task[1:])
        text = asked[node][1]
        if node <= 4:
            rows = retrieval_rows(node, view, cfg, caches[id(view)])
            points = answer_points(table, rows, cfg.retrieval)
            objects = tuple(kg_object(kg, k, a, xy, at)
                            for k, (xy, at) in zip(rows, points, strict=True))
            extra: dict[str, Any] = {}
        else:
            objects, extra = shape.of(node, text)
        out.append(Answer(task=task, scene_id=kg.scene.scene_id, asker_id=asker_id,
                          objects=objects, sentence=text, semantics=cfg.retrieval.semantics,
                          heads=cfg.heads, trust=cfg.trust, extra=extra))
    return out


def answer_stored(
    store: SceneStore, scene_id: str, asker_id: str, tasks: Sequence[str], cfg: HeadsConfig
) -> list[Answer]:
    """Answer ``tasks`` for ``asker_id`` from the stored graph of ``scene_id`` (see the module
    docstring); the KG is rebuilt once, and only when a task needs it."""
    checked = check_tasks(tasks)
    by_sparql = tuple(t for t in checked if t in RETRIEVAL_TASKS and cfg.heads == "rules")
    from_kg = tuple(t for t in checked if t not in by_sparql)
    answers: dict[str, Answer] = {}
    if by_sparql:
        found = answer_all_from_store(store, scene_id, asker_id, by_sparql, cfg.retrieval,
                                      trust=cfg.trust)
        answers.update(zip(by_sparql, found, strict=True))
    if from_kg:
        found = answer_tasks(load_kg(store, scene_id), asker_id, from_kg, cfg)
        answers.update(zip(from_kg, found, strict=True))
    return [answers[t] for t in checked]


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class _Shape:
    """Q5–Q9 answer texts as structure, their objects matched back to the asker's table."""

    kg: EnrichedKG
    a: int  # the asker's agent index
    table: ObjectTable
    motion: MotionConfig

    def of(self, node: int, text: str) -> tuple[tuple[AnswerObject, ...], dict[str, Any]]:
        if node in (5, 7):
            return tuple(self._moving(o) for o in
                         T.parse_answer_objects(text, with_future=True)), {}
        if node == 6:
            return self._other_cav(text)
        if node == 8:
            speed, steering = T.parse_speed_steering(text)
            return (), {"speed": {"name": T.SPEED_CLASSES[speed], "index": speed},
                        "steering": {"name": T.STEERING_CLASSES[steering], "index": steering}}
        waypoints, _ = T.parse_trajectory(text, 6)
        return (), {"waypoints": waypoints.tolist()}

    def _moving(self, o: T.ParsedObject) -> AnswerObject:
        xy = np.asarray(o.location, np.float64)
        cav = matching_cav(self.table, xy, self.motion.cav_match_m)
        k = nearest_row(self.table, xy, self.motion.row_match_m)
        extra = {"future": list(o.future), "action": T.ACTION_CLASSES[o.action],
                 "action_index": o.action}
        at = None if cav is None else cav.agent_id
        if k is not None:
            loc = self.table.xy[k] if cav is None else cav.xy
            found = kg_object(self.kg, k, self.a, (float(loc[0]), float(loc[1])), at)
            return dataclasses.replace(found, extra=extra)
        if cav is not None:
            return self._agent(cav, extra)
        return AnswerObject(iri=None, kind="location", x_m=o.location[0], y_m=o.location[1],
                            cls="unknown", visibility=None, supporting_agents=(),
                            supporting_observations=(), extra=extra)

    def _agent(self, cav: CavState, extra: dict[str, Any]) -> AnswerObject:
        return AnswerObject(iri=iri.agent_iri(self.kg.scene.scene_id, cav.agent_id),
                            kind="agent", x_m=float(cav.xy[0]), y_m=float(cav.xy[1]), cls="car",
                            visibility=None, supporting_agents=(cav.agent_id,),
                            supporting_observations=(), located_at_agent=cav.agent_id,
                            extra=extra)

    def _other_cav(self, text: str) -> tuple[tuple[AnswerObject, ...], dict[str, Any]]:
        other = other_cav(self.table)
        said = parse_nq6_sentence(text)
        action = _NQ6_ACTION.search(text)
        if other is None or said is None or action is None:
            return (), {"other_cav": None, "notable": None, "future": None, "action": None}
        _, future, notable = said
        name = action.group(1)
        extra = {"future": list(future), "action": name,
                 "action_index": T.ACTION_CLASSES.index(name)}
        return (self._agent(other, extra),), {"other_cav": other.agent_id, "notable": notable,
                                               **extra}
