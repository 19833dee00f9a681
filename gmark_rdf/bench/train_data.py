"""Training data of the learned heads, from ``gmark bench make`` folders.

    iter_groups(bench_dir) -> Group per (frame, asker): the scene and its nine questions
    build_retrieval_data / build_motion_data / build_notability_data / build_control_data /
    build_trajectory_data(groups, method, ...) -> features and labels of one head

Features come from the scene the method builds and the question text only, exactly as
``gmark bench run`` builds them for each node (``Group.view``); labels come from the records'
reference answers and reference fields (never features).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gmark_rdf.bench.baselines import build_method_view
from gmark_rdf.bench.metrics import (
    compute_first_collision,
)
from gmark_rdf.bench.records import QARecord, load_questions
from gmark_rdf.bench.run import ASKER_AGENT, load_manifest, parse_bench_scene, read_bench_scene
from gmark_rdf.heads.control import compute_control_inputs, parse_asker_location, parse_asker_plan
from gmark_rdf.heads.learned.control import FEATURES as CONTROL_FEATURES
from gmark_rdf.heads.learned.control import (
    compute_control_row,
)
from gmark_rdf.heads.learned.motion import FEATURES as MOTION_FEATURES
from gmark_rdf.heads.learned.motion import (
    compute_motion_rows,
    residual_targets,
)
from gmark_rdf.heads.learned.notability import FEATURES as NOTABILITY_FEATURES
from gmark_rdf.heads.learned.notability import compute_notability_row
from gmark_rdf.heads.learned.retrieval import (
    TASKS,
    TaskRows,
    compute_task_rows,
    match_labels,
)
from gmark_rdf.heads.learned.trajectory import FEATURES as TRAJECTORY_FEATURES
from gmark_rdf.heads.learned.trajectory import (
    compute_trajectory_row,
)
from gmark_rdf.heads.motion import matching_cav
from gmark_rdf.heads.notability import NotabilityConfig, compute_is_notable, parse_other_cav
from gmark_rdf.heads.objects import MethodView
from gmark_rdf.heads.retrieval import RetrievalConfig
from gmark_rdf.heads.trajectory import compute_trajectory_inputs
from gmark_rdf.qa import text as T
from gmark_rdf.qa.rules import get_rules
from gmark_rdf.scene.model import Scene

RawScene = dict[str, Any]


@dataclass(frozen=True, slots=True, kw_only=True)
class Group:
    """The questions of one (frame, asker) and the scene they are about (read on first use:
    ``gmark train``'s workers read their own groups' scenes)."""

    key: tuple[int, int, str]  # (scenario_index, local_timestamp_index, asker_cav_id)
    path: Path  # the bench scene JSON
    records: Mapping[int, QARecord]
    loaded: list[RawScene] = field(default_factory=list)  # the scene JSON, shared by the askers
    parsed: list[Scene] = field(default_factory=list)  # parse_scene(raw), shared by the askers
    views: dict[tuple[object, ...], MethodView] = field(default_factory=dict)

    @property
    def raw(self) -> RawScene:
        if not self.loaded:
            self.loaded.append(read_bench_scene(self.path))
        return self.loaded[0]

    @property
    def scene(self) -> Scene:
        """``parse_scene(raw)``, parsed once for both askers."""
        if not self.parsed:
            self.parsed.append(parse_bench_scene(self.path, self.raw))
        return self.parsed[0]

    def view(self, method: str, node: int) -> MethodView:
        """The method's evidence as ``gmark bench run`` builds it for ``node``'s question: with
        the asker location and the plan that question states (the scene's plan when it states
        none, e.g. NQ2, NQ6, NQ9); built once per (method, location, plan)."""
        q = self.records[node].question
        loc, plan = parse_asker_location(q), parse_asker_plan(q)
        key = (method, loc, None if plan is None else plan.round(2).tobytes())
        if key not in self.views:
            self.views[key] = self._build_view(method, q)
        return self.views[key]

    def _build_view(self, method: str, q: str) -> MethodView:
        return build_method_view(
            self.raw,
            method,
            asker_id=ASKER_AGENT[self.key[2]],
            asker_xy=parse_asker_location(q),
            asker_plan=parse_asker_plan(q),
            parsed=self.scene,
        )


def iter_groups(bench_dir: str | Path) -> Iterator[Group]:
    """Every (frame, asker) of a bench folder, in scenario / frame / asker order."""
    bench = Path(bench_dir)
    manifest = load_manifest(bench)
    files = {
        (s["scenario_index"], s["local_timestamp_index"]): s["file"] for s in manifest["scenes"]
    }
    groups: dict[tuple[int, int, str], dict[int, QARecord]] = {}
    for r in load_questions(bench / manifest["questions"]):
        groups.setdefault((r.scenario_index, r.local_timestamp_index, r.asker_cav_id), {})[
            r.node
        ] = r
    shared: dict[str, tuple[list[RawScene], list[Scene]]] = {}  # one scene, both askers
    for key in sorted(groups):
        name = files[key[:2]]
        if name not in shared:
            shared.clear()
            shared[name] = ([], [])
        loaded, parsed = shared[name]
        yield Group(
            key=key, path=bench / name, records=groups[key], loaded=loaded, parsed=parsed
        )


def reference_points(record: QARecord) -> list[tuple[float, float]]:
    """The object locations of a record's reference answer."""
    return [o.location for o in T.parse_answer_objects(record.answer, with_future=False)]


@dataclass(slots=True, kw_only=True)
class RetrievalData:
    """(candidate, task) rows: features, labels, and what threshold selection needs."""

    x: list[np.ndarray] = field(default_factory=list)
    y: list[np.ndarray] = field(default_factory=list)
    # per (group, task): candidate points, their row offsets in the stacked data, reference points
    items: list[tuple[str, np.ndarray, int, list[tuple[float, float]]]] = field(
        default_factory=list
    )
    n_rows: int = 0
    scene: list[int] = field(default_factory=list)  # per item, its scenario index
    # per group with a Q4 item and an NQ5 record: that Q4 item's candidates and NQ5's references
    nq5_items: list[tuple[str, np.ndarray, int, list[tuple[float, float]]]] = field(
        default_factory=list
    )

    def add(
        self,
        task: str,
        tr: TaskRows,
        points: np.ndarray,
        ref: list[tuple[float, float]],
        scene: int,
    ) -> None:
        self.x.append(tr.x)
        self.y.append(match_labels(points, ref))
        self.items.append((task, points, self.n_rows, ref))
        self.scene.append(scene)
        self.n_rows += len(tr.rows)

    def row_scenes(self) -> np.ndarray:
        """(rows,) the scenario index of every stacked row."""
        return np.repeat(np.asarray(self.scene, dtype=np.int64), [len(x) for x in self.x])

    def stacked(self) -> tuple[np.ndarray, np.ndarray]:
        from gmark_rdf.heads.learned.retrieval import FEATURES

        if not self.x:
            return np.empty((0, len(FEATURES))), np.empty(0, dtype=np.int64)
        return np.vstack(self.x), np.concatenate(self.y)


def build_retrieval_data(groups: Sequence[Group], method: str, semantics: str) -> RetrievalData:
    rules = get_rules(semantics)
    data = RetrievalData()
    for g in groups:
        tasks = [t for t in TASKS if int(t[1]) in g.records]
        if not tasks:
            continue
        made: dict[int, dict[str, TaskRows]] = {}  # per view (Q1/Q3/Q4 share one)
        for task in tasks:
            view = g.view(method, int(task[1]))
            if id(view) not in made:
                made[id(view)] = compute_task_rows(view.table, view.kg, rules)
            tr = made[id(view)][task]
            points = view.table.xy[list(tr.rows)].reshape(-1, 2)
            data.add(task, tr, points, reference_points(g.records[int(task[1])]), g.key[0])
            if task == "q4" and 5 in g.records:
                _, _, start, _ = data.items[-1]
                data.nq5_items.append(("q5", points, start, reference_points(g.records[5])))
    return data


@dataclass(slots=True, kw_only=True)
class MotionData:
    """One row per reference NQ5 object matched to a table row (other CAVs left out)."""

    x: list[np.ndarray] = field(default_factory=list)
    along: list[np.ndarray] = field(default_factory=list)
    across: list[np.ndarray] = field(default_factory=list)
    action: list[np.ndarray] = field(default_factory=list)
    rule_action: list[np.ndarray] = field(default_factory=list)  # the rule's, per row

    def rule_actions(self) -> np.ndarray:
        return np.concatenate(self.rule_action) if self.rule_action else np.empty(0, np.int64)

    def stacked(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        if not self.x:
            return np.empty((0, len(MOTION_FEATURES))), np.empty(0), np.empty(0), np.empty(0)
        return (
            np.vstack(self.x),
            np.concatenate(self.along),
            np.concatenate(self.across),
            np.concatenate(self.action),
        )


MATCH_ROW_M = 2.0


def build_motion_data(groups: Sequence[Group], method: str) -> MotionData:
    data = MotionData()
    for g in groups:
        rec = g.records.get(5)
        if rec is None:
            continue
        objects = T.parse_answer_objects(rec.answer, with_future=True)
        if not objects:
            continue
        view = g.view(method, 5)
        table = view.table
        rows, futures, actions = [], [], []
        for o in objects:
            loc = np.asarray(o.location, dtype=np.float64)
            if matching_cav(table, loc, MATCH_ROW_M) is not None or not len(table):
                continue
            d = np.linalg.norm(table.xy - loc, axis=1)
            k = int(np.argmin(d))
            if d[k] < MATCH_ROW_M and k not in rows:
                rows.append(k)
                futures.append(o.future)
                actions.append(o.action)
        if not rows:
            continue
        m = compute_motion_rows(table, view.kg, rows)
        along, across = residual_targets(np.asarray(futures), m)
        data.x.append(m.x)
        data.rule_action.append(m.rule_action)
        data.along.append(along)
        data.across.append(across)
        data.action.append(np.asarray(actions, dtype=np.int64))
    return data


def build_notability_data(
    groups: Sequence[Group], method: str, semantics: str
) -> tuple[np.ndarray, np.ndarray]:
    """One row per NQ6 question: features of the other CAV it names, label "is notable"."""
    cfg = NotabilityConfig(retrieval=RetrievalConfig(semantics=semantics))
    x, y = [], []
    for g in groups:
        rec = g.records.get(6)
        other = parse_other_cav(rec.question) if rec is not None else None
        if rec is None or other is None:
            continue
        table = g.view(method, 6).table
        x.append(compute_notability_row(table, other.xy, compute_is_notable(table, other, cfg)))
        y.append(int("is a notable object" in rec.answer))
    return np.asarray(x).reshape(-1, len(NOTABILITY_FEATURES)), np.asarray(y, dtype=np.int64)


def build_control_data(
    groups: Sequence[Group], method: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One row per NQ8 question: the rule's inputs as features; the reference classes (the
    rule's own classes are the features ``held_speed`` / ``held_steering``)."""
    x, speed, steering = [], [], []
    for g in groups:
        rec = g.records.get(8)
        if rec is None or rec.suggested_speed_idx is None or rec.suggested_steering_idx is None:
            continue
        table = g.view(method, 8).table
        inputs = compute_control_inputs(table, rec.question)
        if inputs is None:
            continue
        x.append(compute_control_row(inputs, table.asker.role == "ego"))
        speed.append(rec.suggested_speed_idx)
        steering.append(rec.suggested_steering_idx)
    return (
        np.asarray(x).reshape(-1, len(CONTROL_FEATURES)),
        np.asarray(speed, dtype=np.int64),
        np.asarray(steering, dtype=np.int64),
    )


@dataclass(frozen=True, slots=True, kw_only=True)
class TrajectoryData:
    """Per NQ9 question the rule's features, and what each choice would score: does the plan
    (the reference) collide, does the held-back plan, and the held-back plan's L2."""

    x: np.ndarray
    plan_collides: np.ndarray
    held_collides: np.ndarray
    held_l2_m: np.ndarray


def build_trajectory_data(
    groups: Sequence[Group], method: str, predictor_of: Any = None
) -> TrajectoryData:
    rows: list[np.ndarray] = []
    plan_c, held_c, held_l2 = [], [], []
    for g in groups:
        rec = g.records.get(9)
        if rec is None or rec.future_boxes_bev is None:
            continue
        view = g.view(method, 9)
        predictor = predictor_of(view) if predictor_of is not None else None
        inputs = compute_trajectory_inputs(view.table, predictor=predictor)
        ref, _ = T.parse_trajectory(rec.answer)
        boxes = [np.asarray(b, dtype=np.float64) for b in rec.future_boxes_bev]
        yaws = rec.future_ego_yaw_rad
        rows.append(compute_trajectory_row(inputs, view.table.asker.role == "ego"))
        plan_c.append(compute_first_collision(inputs.plan, boxes, yaws) >= 0)
        held_c.append(compute_first_collision(inputs.held, boxes, yaws) >= 0)
        held_l2.append(float(np.linalg.norm(inputs.held - ref, axis=1).mean()))
    return TrajectoryData(
        x=np.asarray(rows).reshape(-1, len(TRAJECTORY_FEATURES)),
        plan_collides=np.asarray(plan_c, dtype=np.int64),
        held_collides=np.asarray(held_c, dtype=np.int64),
        held_l2_m=np.asarray(held_l2),
    )




# --- merging the data of consecutive parts (parallel building) --------------------------------


def merge_retrieval(parts: Sequence[RetrievalData]) -> RetrievalData:
    """One dataset of parts built in order (row offsets shifted)."""
    out = RetrievalData()
    for p in parts:
        out.x += p.x
        out.y += p.y
        out.items += [(t, pts, start + out.n_rows, ref) for t, pts, start, ref in p.items]
        out.nq5_items += [(t, pts, start + out.n_rows, ref) for t, pts, start, ref in p.nq5_items]
        out.scene += p.scene
        out.n_rows += p.n_rows
    return out


def merge_motion(parts: Sequence[MotionData]) -> MotionData:
    out = MotionData()
    for p in parts:
        out.x += p.x
        out.along += p.along
        out.across += p.across
        out.action += p.action
        out.rule_action += p.rule_action
    return out


def merge_trajectory(parts: Sequence[TrajectoryData]) -> TrajectoryData:
    return TrajectoryData(
        x=np.vstack([p.x for p in parts]) if parts else np.empty((0, len(TRAJECTORY_FEATURES))),
        plan_collides=np.concatenate([p.plan_collides for p in parts]) if parts else np.empty(0),
        held_collides=np.concatenate([p.held_collides for p in parts]) if parts else np.empty(0),
        held_l2_m=np.concatenate([p.held_l2_m for p in parts]) if parts else np.empty(0),
    )
