"""Build many scenes: read scene JSON from files, folders and JSON Lines, build (and validate)
each one, in this process or in worker processes, and hand the results back in input order.

Inputs (:func:`plan_inputs`): a ``.json`` file is one scene; ``-`` is one scene from stdin; a
``.jsonl`` or ``.jsonl.gz`` file holds one scene per line (each may also be a V2X message set,
``gmark msg encode``, decoded into its scene) (blank lines are skipped, lines are
numbered from 1); a folder stands for its ``*.json``, ``*.jsonl`` and ``*.jsonl.gz`` files
(not its sub-folders), in name order.

A scene that cannot be read, decoded, parsed or (when validating) does not conform is a failed
:class:`BuildOutcome` with its problems; the other scenes are built all the same. Bytes are
decoded in the builder (a worker process when there are workers), so the reading process only
reads files.

Workers (:class:`SceneBuilder`): ``workers=0`` builds in this process; ``workers=N`` runs N
processes, each sent chunks of :data:`CHUNK_SCENES` scenes (the per-task cost of a process
pool, ~0.5 ms, is paid once per chunk), with at most two chunks per worker in flight, so a long
JSON Lines file is never read far ahead of the builds. On Linux the workers are forked (they
start in milliseconds with the modules already imported; they are started before the caller
opens a store, so they hold none of its files); elsewhere they are spawned.
"""

from __future__ import annotations

import collections
import gzip
import json
import multiprocessing
import sys
import zlib
from collections.abc import Iterable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Final, Literal

from gmark_rdf.errors import GmarkError, InputError, SceneError
from gmark_rdf.pipeline import SceneGraph, build_scene_graph, validate_scene_graph
from gmark_rdf.rdf.materialize import SceneText
from gmark_rdf.rdf.shacl import Level

JSONL_SUFFIXES: Final = (".jsonl", ".jsonl.gz")
CHUNK_SCENES: Final = 16
STDIN: Final = "-"

InputKind = Literal["json", "jsonl", "stdin", "unreadable"]
FailureKind = Literal["input", "shapes", "error"]


@dataclass(frozen=True, slots=True, kw_only=True)
class InputFile:
    """One file to read scenes from; ``kind="unreadable"`` carries why in ``reason``."""

    path: str
    kind: InputKind
    reason: str = ""


@dataclass(frozen=True, slots=True, kw_only=True)
class SceneSource:
    """The bytes of one scene and where they came from (``line``: 1-based, JSON Lines only);
    ``data`` is None when they could not be read (``reason`` says why)."""

    path: str
    line: int | None
    data: bytes | None
    reason: str = ""

    def where(self) -> str:
        return self.path if self.line is None else f"{self.path}:{self.line}"


@dataclass(frozen=True, slots=True, kw_only=True)
class BuildOutcome:
    """A built scene (``text`` set) or a failed one (``failure`` set: its kind, message and
    problems or SHACL violations)."""

    path: str
    line: int | None
    scene_id: str | None = None
    text: SceneText | None = None
    validate_ms: float | None = None
    failure: dict[str, Any] | None = None

    def where(self) -> str:
        return self.path if self.line is None else f"{self.path}:{self.line}"

    def failure_dict(self) -> dict[str, Any]:
        """Where the scene came from and what is wrong with it (for a summary)."""
        where: dict[str, Any] = {"file": self.path}
        if self.line is not None:
            where["line"] = self.line
        if self.scene_id is not None:
            where["scene_id"] = self.scene_id
        return where | (self.failure or {})


def is_jsonl(path: str | Path) -> bool:
    return str(path).lower().endswith(JSONL_SUFFIXES)


def plan_inputs(paths: Iterable[str]) -> list[InputFile]:
    """The files the command-line inputs stand for (see the module doc), in order."""
    files: list[InputFile] = []
    for given in paths:
        if given == STDIN:
            files.append(InputFile(path=STDIN, kind="stdin"))
            continue
        p = Path(given)
        if p.is_dir():
            found = sorted(c for c in p.iterdir() if c.is_file() and (
                c.suffix.lower() == ".json" or is_jsonl(c)))
            if not found:
                files.append(InputFile(path=given, kind="unreadable",
                                       reason="the folder holds no *.json, *.jsonl or "
                                              "*.jsonl.gz file"))
            files += [InputFile(path=str(c), kind="jsonl" if is_jsonl(c) else "json")
                      for c in found]
        elif not p.exists():
            files.append(InputFile(path=given, kind="unreadable", reason="no such file"))
        else:
            files.append(InputFile(path=given, kind="jsonl" if is_jsonl(p) else "json"))
    return files


def iter_sources(files: Iterable[InputFile]) -> Iterator[SceneSource]:
    """One :class:`SceneSource` per scene of ``files`` (lazily: a JSON Lines file is read as
    the scenes are taken)."""
    for f in files:
        if f.kind == "unreadable":
            yield SceneSource(path=f.path, line=None, data=None, reason=f.reason)
        elif f.kind == "stdin":
            yield SceneSource(path=STDIN, line=None, data=sys.stdin.buffer.read())
        elif f.kind == "json":
            try:
                data = Path(f.path).read_bytes()
            except OSError as exc:
                yield SceneSource(path=f.path, line=None, data=None, reason=str(exc.strerror))
                continue
            yield SceneSource(path=f.path, line=None, data=data)
        else:
            yield from _jsonl_sources(f.path)


def _jsonl_sources(path: str) -> Iterator[SceneSource]:
    n = 0
    try:
        opener = gzip.open if path.lower().endswith(".gz") else open
        with opener(path, "rb") as fh:
            for n, line in enumerate(fh, start=1):
                if line.strip():
                    yield SceneSource(path=path, line=n, data=line)
    except (OSError, EOFError, zlib.error) as exc:  # unreadable, or a damaged .gz
        why = getattr(exc, "strerror", None) or str(exc)
        yield SceneSource(path=path, line=n + 1, data=None,
                          reason=f"{why} (the lines after this one are not read)")


def build_source(source: SceneSource, validate: bool, level: Level, engine: str
                 ) -> BuildOutcome:
    """Decode, parse, build, materialize and (``validate``) check one scene."""
    where: dict[str, Any] = {"path": source.path, "line": source.line}
    if source.data is None:
        return BuildOutcome(**where, failure={
            "kind": "input", "error": f"cannot read {source.where()}: {source.reason}",
            "problems": []})
    try:
        sg = _build_scene_or_message_set(source.data)
        scene_id = sg.scene.scene_id
        validate_ms = None
        if validate:
            report, validate_ms = validate_scene_graph(sg, level, engine)
            if not report.conforms:
                return BuildOutcome(**where, scene_id=scene_id, failure={
                    "kind": "shapes",
                    "error": f"the scene does not conform to the {level} shapes "
                             f"({len(report.violations)} violations)",
                    "violations": [v.to_dict() for v in report.violations]})
    except InputError as exc:
        return BuildOutcome(**where, failure={"kind": "input", **exc.to_dict()})
    except Exception as exc:  # a defect of ours on this scene: the others still get built
        return BuildOutcome(**where, failure={"kind": "error", "error": repr(exc),
                                              "problems": []})
    return BuildOutcome(**where, scene_id=scene_id, text=sg.text, validate_ms=validate_ms)


def _build_scene_or_message_set(data: bytes) -> SceneGraph:
    """The graph of a scene JSON, or of a message set (``gmark msg encode``) decoded into one;
    the JSON is decoded again, by its shape, only when it is not a valid scene."""
    try:
        return build_scene_graph(data)
    except SceneError:
        from gmark_rdf.comm.envelope import body_kind, message_set_to_scene

        try:
            doc = json.loads(data)
        except (ValueError, RecursionError):
            doc = None
        if body_kind(doc) != "messages":
            raise
        return build_scene_graph(message_set_to_scene(doc))


def _build_chunk(sources: list[SceneSource], validate: bool, level: Level, engine: str
                 ) -> list[BuildOutcome]:
    return [build_source(s, validate, level, engine) for s in sources]


def _chunks(sources: Iterable[SceneSource], size: int) -> Iterator[list[SceneSource]]:
    chunk: list[SceneSource] = []
    for s in sources:
        chunk.append(s)
        if len(chunk) == size:
            yield chunk
            chunk = []
    if chunk:
        yield chunk


class SceneBuilder:
    """Builds scenes with ``workers`` processes (0: in this process). Use as a context
    manager; with workers, enter it before opening a store (see the module doc)."""

    def __init__(self, *, workers: int = 0, validate: bool = False, level: Level = "core",
                 engine: str = "pyshacl") -> None:
        if workers < 0:
            raise ValueError("workers must be 0 (build in this process) or more")
        self.workers = workers
        self._args = (validate, level, engine)
        self._pool: ProcessPoolExecutor | None = None

    def __enter__(self) -> SceneBuilder:
        if self.workers:
            method = "fork" if sys.platform == "linux" else "spawn"
            self._pool = ProcessPoolExecutor(self.workers,
                                             mp_context=multiprocessing.get_context(method))
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def build(self, sources: Iterable[SceneSource]) -> Iterator[BuildOutcome]:
        """One outcome per source, in the order of ``sources``."""
        if self._pool is None:
            for s in sources:
                yield build_source(s, *self._args)
            return
        pending: collections.deque[Future[list[BuildOutcome]]] = collections.deque()
        chunks = _chunks(sources, CHUNK_SCENES)
        try:
            for chunk in chunks:
                pending.append(self._pool.submit(_build_chunk, chunk, *self._args))
                if len(pending) >= 2 * self.workers:
                    yield from pending.popleft().result()
            while pending:
                yield from pending.popleft().result()
        except BrokenProcessPool as exc:
            raise GmarkError("a worker process died while building scenes (out of memory?); "
                             "the scenes handed back before it are kept; rerun with fewer "
                             "--workers") from exc


def count_sources(files: Sequence[InputFile]) -> int | None:
    """How many scenes ``files`` hold, when known without reading them (no JSON Lines)."""
    if any(f.kind == "jsonl" for f in files):
        return None
    return len(files)
