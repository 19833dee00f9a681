"""The journaled store: scene graphs served from memory, every write appended to a journal.

``JournaledStore(path)`` keeps the dataset in an in-memory pyoxigraph store and appends every
write (put a scene's N-Triples text, delete a graph, a SPARQL update) as one framed record to
``path/journal.gmj`` before applying it; opening the folder replays the journal. Why: the
on-disk RocksDB store costs ~8 ms of CPU per 600-triple scene on this kind of machine
(~14 µs per quad, parallel writers do not help), the in-memory store + an append ~1.5 ms.

Durability: a write is in the journal file (the OS page cache) when the call returns, so it
survives a killed process; :meth:`flush` fsyncs the journal (survives power loss; the service
acknowledges after a group-committed flush by default). A record torn by a crash (only ever the
last one) is cut off on the next open; damage anywhere else stops the open with an error
(the file format: :mod:`gmark_rdf.rdf.journal_format`).

:class:`JournalWriter` appends scene puts without loading the dataset (batch builds).

Compaction: when superseded records (replaced or deleted scenes) hold ≥ 64 MiB and half the
file, the journal is rewritten as one record of the current dataset (temporary file, fsync,
atomic rename), on open or right after the write that crossed the line; writes wait for it.

Limits (stated in the README): the dataset must fit in memory (~0.3 KB per quad, measured);
one writing process per folder (an exclusive lock on the journal).
"""

from __future__ import annotations

import fcntl
import mmap
import os
import threading
from pathlib import Path
from typing import Final

import pyoxigraph as ox

from gmark_rdf.errors import ConfigError, NotFoundError, QueryError, StoreUnavailableError
from gmark_rdf.rdf import iri
from gmark_rdf.rdf.journal_format import (
    DATASET,
    DELETE,
    JOURNAL_NAME,
    MAGIC,
    PUT,
    PUT_TRIG,
    UPDATE,
    JournalError,
    frame,
    intact_records,
    lock,
    put_record,
    start,
    write_record,
)
from gmark_rdf.rdf.materialize import SceneText
from gmark_rdf.rdf.store import PREFIXES, OxigraphStore, checked_graph

__all__ = ["JOURNAL_NAME", "JournalError", "JournalWriter", "JournaledStore",
           "open_scene_writer", "open_store_folder"]

_COMPACT_MIN_BYTES: Final = 64 << 20  # and superseded records at least half the file


class JournaledStore(OxigraphStore):
    """In-memory pyoxigraph store whose writes are journaled to ``path`` (see module doc)."""

    def __init__(self, path: str | Path, *, flush_each_write: bool = True,
                 read_only: bool = False) -> None:
        """``read_only``: replay a journal another process may be writing (no lock, the
        file is left as it is) and refuse writes."""
        super().__init__(None, flush_each_write=flush_each_write)
        self.journal_dir = Path(path)
        self.journal_path = self.journal_dir / JOURNAL_NAME
        self.read_only = read_only
        self._write_lock = threading.Lock()  # journal order = the order the store saw
        self._fd_lock = threading.Lock()  # fsync vs the file swap of a compaction
        self._live: dict[str, int] = {}  # graph -> size of the record holding its text
        self._dead = 0  # bytes of superseded records
        if read_only:
            self._fd = os.open(self.journal_path, os.O_RDONLY)
        else:
            self.journal_dir.mkdir(parents=True, exist_ok=True)
            self._fd = os.open(self.journal_path, os.O_RDWR | os.O_CREAT | os.O_APPEND, 0o644)
        try:
            if not read_only:
                lock(self._fd, self.journal_dir)
            self._replay()
            if not read_only:
                self._compact_if_worth_it()
        except BaseException:
            os.close(self._fd)
            raise

    @property
    def persistent(self) -> bool:
        return True

    # -- journal
    def _replay(self) -> None:
        """Apply every record; cut off a torn last record."""
        with open(self.journal_path, "rb") as f:
            data = f.read()
        if not start(data, None if self.read_only else self._fd, self.journal_path):
            return
        pos = len(MAGIC)
        for kind, payload, size in intact_records(data, self.journal_path):
            if kind in (PUT, PUT_TRIG):
                graph, _, text = payload.partition(b"\n")
                node = ox.NamedNode(graph.decode())
                if self.store.contains_named_graph(node):
                    self.store.remove_graph(node)
                if kind == PUT:
                    self.store.load(text, format=ox.RdfFormat.N_TRIPLES, to_graph=node,
                                    lenient=True)
                else:
                    self.store.load(text, format=ox.RdfFormat.TRIG)
                self._supersede(node.value, size)
            elif kind == DELETE:
                node = ox.NamedNode(payload.decode())
                if self.store.contains_named_graph(node):
                    self.store.remove_graph(node)
                self._supersede(node.value, None)
                self._dead += size
            elif kind == UPDATE:
                self.store.update(payload.decode())
            elif kind == DATASET:
                self.store.load(payload, format=ox.RdfFormat.TRIG)
                graphs = [g.value for g in self.store.named_graphs() if isinstance(g, ox.NamedNode)]
                share = len(payload) // max(1, len(graphs))
                self._live.update(dict.fromkeys(graphs, share))
            else:
                raise JournalError(f"{self.journal_path}: unknown record kind at byte {pos}")
            pos += size
        if pos < len(data) and not self.read_only:
            os.ftruncate(self._fd, pos)
            os.fsync(self._fd)

    def _supersede(self, graph: str, size: int | None) -> None:
        """Book-keeping for compaction: ``graph``'s text is now in a record of ``size`` bytes
        (``None``: the graph was deleted)."""
        self._dead += self._live.pop(graph, 0)
        if size is not None:
            self._live[graph] = size

    def _compact_if_worth_it(self) -> None:
        if self._dead >= _COMPACT_MIN_BYTES and 2 * self._dead >= os.fstat(self._fd).st_size:
            self._compact()

    def _append(self, record: bytes) -> int:
        """:func:`_write_record` (refused read-only), flushed when ``flush_each_write``."""
        if self.read_only:
            raise StoreUnavailableError(f"the store at {self.journal_dir} is open read-only")
        start = write_record(self._fd, record)
        if self.flush_each_write:
            self.flush()
        return start

    def compact(self) -> None:
        """Rewrite the journal as one record of the current dataset (atomic file replace).
        Runs by itself when superseded records hold ≥ 64 MiB and half the file, on open or
        after a write; writes wait for it, reads do not."""
        with self._write_lock:
            self._compact()

    def _compact(self) -> None:  # the write lock is held
        tmp = self.journal_path.with_suffix(".tmp")
        data = self.store.dump(format=ox.RdfFormat.TRIG, prefixes=PREFIXES) or b""
        with open(tmp, "wb") as f:
            f.write(MAGIC)
            if data:
                f.write(frame(DATASET, data))
            f.flush()
            os.fsync(f.fileno())
        fd = os.open(tmp, os.O_RDWR | os.O_APPEND)
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        os.replace(tmp, self.journal_path)
        dir_fd = os.open(self.journal_dir, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
        with self._fd_lock:
            os.close(self._fd)
            self._fd = fd
        # every graph's text now lives in the one dataset record: each graph is booked for an
        # equal share of it (an estimate), nothing is superseded yet
        share = len(data) // max(1, len(self._live))
        self._live = dict.fromkeys(self._live, share)
        self._dead = 0

    # -- writes: journal first, then the in-memory store, under one lock (journal order is
    # the order the store saw)
    def put_scene(self, scene_id: str, text: SceneText) -> int:
        graph = checked_graph(scene_id, text)
        record = put_record(scene_id, text)
        with self._write_lock:
            start = self._append(record)
            try:
                self._apply_put(graph, text)
            except BaseException:
                os.ftruncate(self._fd, start)  # the store did not take it
                raise
            self._supersede(graph.value, len(record))
            self._compact_if_worth_it()
        return text.triples

    def delete_scene(self, scene_id: str) -> bool:
        graph = ox.NamedNode(iri.scene_graph_iri(scene_id))
        with self._write_lock:
            if not self.store.contains_named_graph(graph):
                return False
            record = frame(DELETE, graph.value.encode())
            self._append(record)
            self.store.remove_graph(graph)
            self._supersede(graph.value, None)
            self._dead += len(record)
            self._compact_if_worth_it()
        return True

    def update_raw(self, update: str) -> None:
        try:
            ox.Store().update(update)  # refuse what does not parse before journaling it
        except SyntaxError as exc:
            raise QueryError(f"the update is not valid SPARQL: {exc}") from exc
        except Exception:
            # a failure that needs the data (DROP of a missing graph, …) happens again below,
            # on the real store, and the journal record is rolled back
            pass
        with self._write_lock:
            start = self._append(frame(UPDATE, update.encode()))
            try:
                self.store.update(update)
            except BaseException as exc:
                os.ftruncate(self._fd, start)  # the store did not take it
                if isinstance(exc, RuntimeError):  # fails on the data: DROP of a missing graph, …
                    raise QueryError(f"the update failed on the data: {exc}") from exc
                raise

    def flush(self) -> None:
        """fsync the journal: every write so far survives a power loss."""
        if not self.read_only:
            with self._fd_lock:
                os.fsync(self._fd)

    def close(self) -> None:
        try:
            self.flush()
        finally:
            with self._fd_lock:
                os.close(self._fd)
            del self.store


class JournalWriter:
    """Appends scene puts to the journal of folder ``path`` without loading its dataset: what
    ``gmark build --store`` needs (~0.1 ms a scene, against ~2 ms to load it into an in-memory
    store as well, and no replay of what the folder holds when it opens).

    It takes the lock a :class:`JournaledStore` takes (a folder that a server or another
    writer has open is refused, never written beside it), checks every record as an open
    does (a torn last record is cut off; damage before it is a :class:`JournalError`), and
    appends records in :class:`JournaledStore`'s format, which the next open replays. It never
    compacts: the next :class:`JournaledStore` open does when it is worth it."""

    def __init__(self, path: str | Path, *, flush_each_write: bool = True) -> None:
        self.journal_dir = Path(path)
        self.journal_path = self.journal_dir / JOURNAL_NAME
        self.flush_each_write = flush_each_write
        self.journal_dir.mkdir(parents=True, exist_ok=True)
        self._fd = os.open(self.journal_path, os.O_RDWR | os.O_CREAT | os.O_APPEND, 0o644)
        try:
            lock(self._fd, self.journal_dir)
            self._check()
        except BaseException:
            os.close(self._fd)
            raise

    def _check(self) -> None:
        size = os.fstat(self._fd).st_size
        if size == 0:
            start(b"", self._fd, self.journal_path)
            return
        with mmap.mmap(self._fd, 0, access=mmap.ACCESS_READ) as data:
            if not start(data, self._fd, self.journal_path):
                return
            end = len(MAGIC) + sum(size for _, _, size in
                                    intact_records(data, self.journal_path))
        if end < size:
            os.ftruncate(self._fd, end)
            os.fsync(self._fd)

    @property
    def persistent(self) -> bool:
        return True

    def put_scene(self, scene_id: str, text: SceneText) -> int:
        """Journal ``text`` as the scene's graph (replacing any earlier version on replay)."""
        write_record(self._fd, put_record(scene_id, text))
        if self.flush_each_write:
            self.flush()
        return text.triples

    def flush(self) -> None:
        """fsync the journal: every put so far survives a power loss."""
        os.fsync(self._fd)

    def close(self) -> None:
        try:
            self.flush()
        finally:
            os.close(self._fd)


STORE_ENGINES: Final = ("journal", "rocksdb")


def _folder_engine(folder: Path, engine: str, read_only: bool) -> str:
    """The kind of store (``journal`` or ``rocksdb``) to open in ``folder`` (see
    :func:`open_store_folder`)."""
    if read_only and not folder.is_dir():
        raise NotFoundError(f"no store at {folder}")
    if folder.exists() and not folder.is_dir():
        raise ConfigError(f"{folder} is not a folder")
    held = ("journal" if (folder / JOURNAL_NAME).exists()
            else "rocksdb" if (folder / "CURRENT").exists() else None)
    if engine not in ("auto", *STORE_ENGINES):
        raise ConfigError(f"unknown store engine {engine!r}; accepted: auto, "
                          + ", ".join(STORE_ENGINES))
    if engine != "auto" and held is not None and held != engine:
        raise ConfigError(f"{folder} holds a {held} store, not a {engine} one")
    if held is None and folder.is_dir() and any(folder.iterdir()):
        raise ConfigError(f"{folder} is neither empty nor a gmark store folder")
    if read_only and held is None:
        raise NotFoundError(f"no store at {folder}")
    return held or ("journal" if engine == "auto" else engine)


def open_store_folder(path: str | Path, engine: str = "auto", *,
                      flush_each_write: bool = True, read_only: bool = False) -> OxigraphStore:
    """The store kept in folder ``path``: a journal (:class:`JournaledStore`) or an embedded
    RocksDB store (``OxigraphStore(path)``). ``engine="auto"`` follows what the folder holds
    and makes a journal in a new or empty folder; a named engine must match the folder.
    ``read_only`` opens an existing store beside the process that writes it."""
    folder = Path(path)
    if _folder_engine(folder, engine, read_only) == "journal":
        return JournaledStore(folder, flush_each_write=flush_each_write, read_only=read_only)
    return OxigraphStore(folder, flush_each_write=flush_each_write, read_only=read_only)


def open_scene_writer(path: str | Path, *, flush_each_write: bool = True
                      ) -> JournalWriter | OxigraphStore:
    """Where scenes are only written (``gmark build --store``): a :class:`JournalWriter` for
    a journal folder (or a new or empty one), the RocksDB store of a RocksDB folder."""
    folder = Path(path)
    if _folder_engine(folder, "auto", False) == "journal":
        return JournalWriter(folder, flush_each_write=flush_each_write)
    return OxigraphStore(folder, flush_each_write=flush_each_write)
