"""V2V-GoT-QA records: typed record, JSON (questions) and JSON Lines (answers) I/O.

A question file is a JSON array of LLaVA conversation records (BENCHMARK.md §2). An answer file
is JSON Lines: the record plus ``"outputs": text``; other systems' files need only ``id`` and
``outputs`` (and ``qa_type_id`` or the question text when several nodes share one file).

Public API:
    QARecord                     one question with its reference answer (frozen, typed)
    AnswerRecord                 one system answer (``output`` is None when missing / not text)
    record_from_dict(d, index)   -> QARecord (raises InputError naming record index and field)
    record_to_dict(r)            -> dict in the official field layout (+ ``qa_type_id``)
    load_questions(path) / save_questions(records, path)
    load_answers(path) / save_answers(records, outputs, path)

Extension fields written by gmark (ignored by the official tools): ``qa_type_id`` (11..19) and,
on NQ9 records, ``gmark_future_gt_boxes_bev``: for each of the 6 waypoints (frames t+5 … t+30)
the ground-truth boxes ``[x, y, l, w, yaw_rad]`` mapped into CAV_EGO's LiDAR frame at t (the
asker's own body left out), and ``gmark_future_ego_yaw_rad``: CAV_EGO's heading at those frames
in the same frame, so the collision rate can be computed without the kit.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gmark_rdf.bench.jsonl import json_lines, read_text
from gmark_rdf.errors import InputError, Problem
from gmark_rdf.qa.text import infer_node

Box5 = tuple[float, float, float, float, float]
FutureBoxes = tuple[tuple[Box5, ...], ...]  # per waypoint frame: boxes [x, y, l, w, yaw]
FutureGroundTruth = tuple[FutureBoxes, tuple[float, ...]]  # (boxes, CAV_EGO yaw per waypoint)
ASKERS: tuple[str, ...] = ("ego", "1")
FUTURE_BOXES_KEY = "gmark_future_gt_boxes_bev"
FUTURE_EGO_YAW_KEY = "gmark_future_ego_yaw_rad"
QA_TYPE_OFFSET = 10


@dataclass(frozen=True, slots=True, kw_only=True)
class QARecord:
    """One V2V-GoT-QA question with its reference answer. ``node`` is 1..9 (qa_type_id − 10)."""

    id: int
    node: int
    question: str
    answer: str
    scenario_index: int
    local_timestamp_index: int
    global_timestamp_index: int
    asker_cav_id: str
    qa_sub_type: int | tuple[int | float, ...] | None = None
    future_trajectory_str_in_ego: str = ""
    future_trajectory_str_in_self: str = ""
    cav_ego_lidar_pose: tuple[float, ...] = ()
    cav_1_lidar_pose: tuple[float, ...] = ()
    distance_to_waypoint: tuple[float, ...] | None = None
    future_time: tuple[float, ...] | None = None
    has_nearby_cav: tuple[tuple[int, bool], ...] | None = None
    another_cav_is_notable_object: int | None = None
    suggested_speed_idx: int | None = None
    suggested_steering_idx: int | None = None
    dist: float | None = None
    angle: float | None = None
    future_boxes_bev: FutureBoxes | None = None
    future_ego_yaw_rad: tuple[float, ...] | None = None
    extras: tuple[tuple[str, object], ...] = field(default=())

    def __post_init__(self) -> None:
        if not 1 <= self.node <= 9:
            raise ValueError(f"node must be 1..9, got {self.node}")
        if self.asker_cav_id not in ASKERS:
            raise ValueError(f"asker_cav_id must be 'ego' or '1', got {self.asker_cav_id!r}")
        for name in ("cav_ego_lidar_pose", "cav_1_lidar_pose"):
            pose = getattr(self, name)
            if pose and len(pose) != 16:
                raise ValueError(f"{name} must hold 16 numbers (row-major 4x4), got {len(pose)}")

    @property
    def qa_type_id(self) -> int:
        return QA_TYPE_OFFSET + self.node

    @property
    def key(self) -> tuple[int, int]:
        """(node, id): ids restart at 0 in every node, as in the official per-node files."""
        return (self.node, self.id)


@dataclass(frozen=True, slots=True, kw_only=True)
class AnswerRecord:
    """One system answer. ``node`` is None when the line names none and its question is absent."""

    id: int
    node: int | None
    output: str | None


# --- dict <-> record ----------------------------------------------------------------------------


class _Reader:
    """Collects problems while reading one record dict."""

    def __init__(self, d: dict[str, Any], index: int, what: str) -> None:
        self.d, self.index, self.what = d, index, what
        self.problems: list[Problem] = []

    def ptr(self, key: str) -> str:
        return f"/{self.index}/{key}"

    def fail(self, key: str, found: object, expected: str) -> None:
        self.problems.append(
            Problem(pointer=self.ptr(key), found=repr(found)[:80], expected=expected)
        )

    def int_(self, key: str, *, required: bool = True, digits_ok: bool = False) -> int | None:
        v = self.d.get(key)
        if v is None and not required:
            return None
        if digits_ok and isinstance(v, str) and v.strip().isdigit():
            return int(v.strip())  # ids released as strings ("12")
        if isinstance(v, bool) or not isinstance(v, int):
            if isinstance(v, float) and v.is_integer():
                return int(v)
            self.fail(key, v, "an integer")
            return None
        return v

    def str_(self, key: str, *, required: bool = True, default: str = "") -> str:
        v = self.d.get(key)
        if v is None and not required:
            return default
        if not isinstance(v, str):
            self.fail(key, v, "a string")
            return default
        return v

    def floats(self, key: str, *, length: int | None = None) -> tuple[float, ...] | None:
        v = self.d.get(key)
        if v is None:
            return None
        ok = isinstance(v, list) and all(
            isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) for x in v
        )
        if not ok or (length is not None and len(v) != length):
            self.fail(key, v, f"a list of {length or 'some'} finite numbers")
            return None
        return tuple(float(x) for x in v)

    def float_(self, key: str) -> float | None:
        v = self.d.get(key)
        if v is None:
            return None
        if isinstance(v, bool) or not isinstance(v, int | float):
            self.fail(key, v, "a number")
            return None
        return float(v)


_KNOWN = {
    "id",
    "conversations",
    "scenario_index",
    "local_timestamp_index",
    "global_timestamp_index",
    "qa_sub_type",
    "future_trajectory_str_in_ego",
    "future_trajectory_str_in_self",
    "asker_cav_id",
    "cav_ego_lidar_pose",
    "cav_1_lidar_pose",
    "distance_to_waypoint",
    "future_time",
    "has_nearby_cav",
    "another_cav_is_notable_object",
    "suggested_speed_idx",
    "suggested_steering_idx",
    "dist",
    "angle",
    "qa_type_id",
    FUTURE_BOXES_KEY,
    FUTURE_EGO_YAW_KEY,
    "outputs",
}


def _conversation(r: _Reader) -> tuple[str, str]:
    conv = r.d.get("conversations")
    if (
        not isinstance(conv, list)
        or len(conv) < 2
        or not all(isinstance(c, dict) for c in conv[:2])
    ):
        r.fail("conversations", conv, "[{from: human, value: Q}, {from: gpt, value: A}]")
        return "", ""
    q, a = conv[0].get("value"), conv[1].get("value")
    if not isinstance(q, str):
        r.fail("conversations/0/value", q, "the question text")
    if not isinstance(a, str):
        r.fail("conversations/1/value", a, "the reference answer text")
    return (q if isinstance(q, str) else ""), (a if isinstance(a, str) else "")


def _node_of(r: _Reader, question: str) -> int | None:
    qt = r.d.get("qa_type_id")
    if qt is not None:
        if isinstance(qt, int) and not isinstance(qt, bool) and 11 <= qt <= 19:
            return qt - QA_TYPE_OFFSET
        r.fail("qa_type_id", qt, "an integer 11..19 (NQ1..NQ9)")
        return None
    return _refine_nq5(infer_node(question), r.d)


_NQ7_ONLY_FIELDS = ("has_nearby_cav", "another_cav_is_notable_object")


def _refine_nq5(node: int | None, d: dict[str, Any]) -> int | None:
    """NQ5 and NQ7 share a body; the NQ7-only record fields (BENCHMARK.md §2) decide when the
    context (a prediction at test time) carries no NQ6 sentence."""
    if node == 5 and any(d.get(k) is not None for k in _NQ7_ONLY_FIELDS):
        return 7
    return node


def _qa_sub_type(r: _Reader) -> int | tuple[int | float, ...] | None:
    v = r.d.get("qa_sub_type")
    if v is None:
        return None
    if isinstance(v, int) and not isinstance(v, bool):
        return v
    if isinstance(v, list) and all(
        isinstance(x, int | float) and not isinstance(x, bool) for x in v
    ):
        return tuple(v)
    r.fail("qa_sub_type", v, "an integer or a list of numbers")
    return None


def _nearby(r: _Reader) -> tuple[tuple[int, bool], ...] | None:
    v = r.d.get("has_nearby_cav")
    if v is None:
        return None
    if isinstance(v, dict) and all(isinstance(b, bool) for b in v.values()):
        try:
            return tuple(sorted((int(k), b) for k, b in v.items()))
        except ValueError:
            pass
    r.fail("has_nearby_cav", v, "an object mapping metres (10..50) to booleans")
    return None


def _box5(b: object) -> Box5 | None:
    if not isinstance(b, list) or len(b) != 5:
        return None
    if not all(isinstance(x, int | float) and not isinstance(x, bool) for x in b):
        return None
    vals = tuple(float(x) for x in b)
    return vals if all(math.isfinite(x) for x in vals) else None  # type: ignore[return-value]


def _future_boxes(r: _Reader) -> tuple[tuple[Box5, ...], ...] | None:
    v = r.d.get(FUTURE_BOXES_KEY)
    if v is None:
        return None
    if isinstance(v, list) and all(isinstance(fb, list) for fb in v):
        frames = [[_box5(b) for b in fb] for fb in v]
        if all(b is not None for fb in frames for b in fb):
            return tuple(tuple(b for b in fb if b is not None) for fb in frames)
    r.fail(FUTURE_BOXES_KEY, v, "a list per waypoint of [x, y, l, w, yaw_rad] boxes")
    return None


def record_from_dict(d: object, index: int) -> QARecord:
    """One question record; raises InputError with a pointer per wrong field."""
    if not isinstance(d, dict):
        raise InputError(
            f"record {index} is not a JSON object",
            [Problem(pointer=f"/{index}", found=type(d).__name__, expected="a record object")],
        )
    r = _Reader(d, index, "question")
    question, answer = _conversation(r)
    node = _node_of(r, question)
    if node is None and not r.problems:
        r.fail("qa_type_id", None, "qa_type_id 11..19, or a question text of a known node")
    rid = r.int_("id", digits_ok=True)
    scen = r.int_("scenario_index")
    local = r.int_("local_timestamp_index")
    glob = r.int_("global_timestamp_index")
    asker = r.str_("asker_cav_id")
    if asker and asker not in ASKERS:
        r.fail("asker_cav_id", asker, "'ego' or '1'")
    values: dict[str, Any] = dict(
        qa_sub_type=_qa_sub_type(r),
        future_trajectory_str_in_ego=r.str_("future_trajectory_str_in_ego", required=False),
        future_trajectory_str_in_self=r.str_("future_trajectory_str_in_self", required=False),
        cav_ego_lidar_pose=r.floats("cav_ego_lidar_pose", length=16) or (),
        cav_1_lidar_pose=r.floats("cav_1_lidar_pose", length=16) or (),
        distance_to_waypoint=r.floats("distance_to_waypoint"),
        future_time=r.floats("future_time"),
        has_nearby_cav=_nearby(r),
        another_cav_is_notable_object=r.int_("another_cav_is_notable_object", required=False),
        suggested_speed_idx=r.int_("suggested_speed_idx", required=False),
        suggested_steering_idx=r.int_("suggested_steering_idx", required=False),
        dist=r.float_("dist"),
        angle=r.float_("angle"),
        future_boxes_bev=_future_boxes(r),
        future_ego_yaw_rad=r.floats(FUTURE_EGO_YAW_KEY),
    )
    if r.problems:
        raise InputError(f"question record {index} is malformed", r.problems)
    extras = tuple((k, v) for k, v in d.items() if k not in _KNOWN)
    if rid is None or node is None or scen is None or local is None or glob is None:
        raise InputError(f"question record {index} is malformed")  # unreachable: problems set
    return QARecord(
        id=rid,
        node=node,
        question=question,
        answer=answer,
        scenario_index=scen,
        local_timestamp_index=local,
        global_timestamp_index=glob,
        asker_cav_id=asker,
        extras=extras,
        **values,
    )


def record_to_dict(rec: QARecord) -> dict[str, object]:
    """The official layout; node-specific fields only where the official files have them."""
    d: dict[str, object] = {
        "id": rec.id,
        "conversations": [
            {"from": "human", "value": rec.question},
            {"from": "gpt", "value": rec.answer},
        ],
        "scenario_index": rec.scenario_index,
        "local_timestamp_index": rec.local_timestamp_index,
        "global_timestamp_index": rec.global_timestamp_index,
        "qa_sub_type": list(rec.qa_sub_type)
        if isinstance(rec.qa_sub_type, tuple)
        else rec.qa_sub_type,
    }
    if rec.node in (8, 9):
        d["suggested_speed_idx"] = rec.suggested_speed_idx
        d["suggested_steering_idx"] = rec.suggested_steering_idx
        d["dist"] = rec.dist
        d["angle"] = rec.angle
    if rec.node in (1, 3, 4, 5, 7):
        d["distance_to_waypoint"] = (
            list(rec.distance_to_waypoint) if rec.distance_to_waypoint is not None else None
        )
        d["future_time"] = list(rec.future_time) if rec.future_time is not None else None
    d["future_trajectory_str_in_ego"] = rec.future_trajectory_str_in_ego
    d["future_trajectory_str_in_self"] = rec.future_trajectory_str_in_self
    d["asker_cav_id"] = rec.asker_cav_id
    d["cav_ego_lidar_pose"] = list(rec.cav_ego_lidar_pose)
    d["cav_1_lidar_pose"] = list(rec.cav_1_lidar_pose)
    if rec.node == 7:
        d["has_nearby_cav"] = {str(k): v for k, v in rec.has_nearby_cav or ()}
        d["another_cav_is_notable_object"] = rec.another_cav_is_notable_object
    d["qa_type_id"] = rec.qa_type_id
    if rec.future_boxes_bev is not None:
        d[FUTURE_BOXES_KEY] = [[list(b) for b in boxes] for boxes in rec.future_boxes_bev]
    if rec.future_ego_yaw_rad is not None:
        d[FUTURE_EGO_YAW_KEY] = list(rec.future_ego_yaw_rad)
    for k, v in rec.extras:
        d.setdefault(k, v)
    return d


# --- files --------------------------------------------------------------------------------------


def _read_json(path: Path) -> object:
    """A JSON document; a JSON Lines file (one record per line) is read as the array of its
    lines."""
    text = read_text(path, what="questions file (UTF-8 JSON)")
    try:
        return json.loads(text)
    except (ValueError, RecursionError) as exc:  # an int past 4,300 digits; nested too deeply
        if isinstance(exc, json.JSONDecodeError) and exc.msg == "Extra data":
            try:
                return [json.loads(line) for line in text.splitlines() if line.strip()]
            except (ValueError, RecursionError):
                pass
        raise InputError(
            f"{path} is not valid JSON",
            [Problem(pointer="", found=str(exc)[:120], expected="a JSON array of records")],
        ) from exc


def _in_file(path: str | Path, exc: InputError) -> InputError:
    return InputError(f"{path}: {exc}", exc.problems)


def load_questions(path: str | Path) -> list[QARecord]:
    """A JSON array of records; duplicate (node, id) keys are an error."""
    data = _read_json(Path(path))
    if not isinstance(data, list):
        raise InputError(
            f"{path} must hold a JSON array of records",
            [Problem(pointer="", found=type(data).__name__, expected="array")],
        )
    try:
        records = [record_from_dict(d, i) for i, d in enumerate(data)]
    except InputError as exc:
        raise _in_file(path, exc) from exc
    seen: dict[tuple[int, int], int] = {}
    for i, rec in enumerate(records):
        if rec.key in seen:
            raise InputError(
                f"{path}: duplicate id {rec.id} in NQ{rec.node}",
                [
                    Problem(
                        pointer=f"/{i}/id",
                        found=str(rec.id),
                        expected=f"an id unique within NQ{rec.node} "
                        f"(first at record {seen[rec.key]})",
                    )
                ],
            )
        seen[rec.key] = i
    return records


def save_questions(records: Iterable[QARecord], path: str | Path) -> None:
    Path(path).write_text(json.dumps([record_to_dict(r) for r in records]), encoding="utf-8")


def _answer_from_dict(d: object, index: int) -> AnswerRecord:
    if not isinstance(d, dict):
        raise InputError(
            f"answer line {index + 1} is not a JSON object",
            [
                Problem(
                    pointer=f"/{index}",
                    found=type(d).__name__,
                    expected="an object with id, outputs",
                )
            ],
        )
    r = _Reader(d, index, "answer")
    rid = r.int_("id", digits_ok=True)
    node: int | None = None
    qt = d.get("qa_type_id")
    if qt is not None:
        node = _node_of(r, "")
    else:
        conv = d.get("conversations")
        if isinstance(conv, list) and conv and isinstance(conv[0], dict):
            q = conv[0].get("value")
            node = _refine_nq5(infer_node(q), d) if isinstance(q, str) else None
    if r.problems:
        raise InputError(f"answer line {index + 1} is malformed", r.problems)
    out = d.get("outputs")
    return AnswerRecord(id=rid, node=node, output=out if isinstance(out, str) else None)  # type: ignore[arg-type]


def load_answers(path: str | Path) -> list[AnswerRecord]:
    """JSON Lines (plain or gzip); blank lines are skipped; a line that is not JSON is an
    InputError. A file holding one JSON array of answer objects is read as well."""
    p = Path(path)
    text = read_text(p, what="answers file (UTF-8 JSON Lines)")
    data: Any = None
    if text.lstrip().startswith("["):
        try:
            data = json.loads(text)
        except (ValueError, RecursionError):
            data = None  # not one array: lines (a bad one is named there)
    if isinstance(data, list) and all(isinstance(d, dict) for d in data):
        rows: Iterable[tuple[int, Any]] = enumerate(data)
    else:
        rows = json_lines(text.splitlines(), p, what="one JSON object per line")
    answers = []
    for i, d in rows:  # a line that is not JSON raises here, naming the file already
        try:
            answers.append(_answer_from_dict(d, i))
        except InputError as exc:
            raise _in_file(p, exc) from exc
    return answers


def save_answers(records: Sequence[QARecord], outputs: Sequence[str], path: str | Path) -> None:
    """Write ``record + outputs`` lines (the official answer layout)."""
    if len(records) != len(outputs):
        raise ValueError("records and outputs must have the same length")
    with Path(path).open("w", encoding="utf-8") as fh:
        for rec, out in zip(records, outputs, strict=True):
            d = record_to_dict(rec)
            d["outputs"] = out
            fh.write(json.dumps(d) + "\n")
