"""The journal's file format: framed records, reading them back, appending one, the lock.

A journal file is ``MAGIC`` then records. A record is a header (payload length, payload
CRC-32, one byte of kind; then a CRC-32 of those three fields) and the payload. The file is
only ever appended to, so a crash can tear only the last record: :func:`intact_records` stops
there (the opener cuts it off); damage anywhere else, a corrupt length included, is a
:class:`JournalError` instead of silently dropping the records after it. One process writes a
folder at a time: :func:`lock`.

Record kinds: ``PUT`` (a graph IRI line then its N-Triples; journals before 2026-12-15 hold
TriG puts, ``PUT_TRIG``), ``DELETE`` (a graph IRI), ``UPDATE`` (SPARQL Update text),
``DATASET`` (the whole dataset as TriG, written by a compaction).
"""

from __future__ import annotations

import fcntl
import mmap
import os
import struct
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import Final

from gmark_rdf.errors import GmarkError, StoreUnavailableError
from gmark_rdf.rdf.materialize import SceneText
from gmark_rdf.rdf.store import checked_graph

JOURNAL_NAME: Final = "journal.gmj"
MAGIC: Final = b"GMARK-JOURNAL-1\n"
# record header: payload length, crc32 of the payload, kind, crc32 of the three fields before
FIELDS: Final = struct.Struct("<QIc")
HEAD_SIZE: Final = FIELDS.size + 4
PUT, PUT_TRIG, DELETE, UPDATE, DATASET = b"T", b"P", b"D", b"U", b"Q"


class JournalError(GmarkError):
    """The journal cannot be read back (damaged before its last record)."""


def frame(kind: bytes, payload: bytes) -> bytes:
    fields = FIELDS.pack(len(payload), zlib.crc32(payload), kind)
    return fields + struct.pack("<I", zlib.crc32(fields)) + payload


def put_record(scene_id: str, text: SceneText) -> bytes:
    return frame(PUT, checked_graph(scene_id, text).value.encode() + b"\n" + text.ntriples())


def lock(fd: int, folder: Path) -> None:
    """The one-writer-per-folder lock (exclusive, not waited for)."""
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        raise StoreUnavailableError(f"the store at {folder} is in use by another process"
                                    ) from exc


def start(data: bytes | mmap.mmap, fd: int | None, path: Path) -> bool:
    """Whether ``data`` (the journal file) holds records to read: False for a new file, or
    one torn while it was created (made a new journal when ``fd`` is writable); a file that
    is no journal is a :class:`JournalError`."""
    head = data[:len(MAGIC)]
    if len(head) < len(MAGIC) and MAGIC.startswith(head):
        if fd is not None:
            os.ftruncate(fd, 0)
            os.write(fd, MAGIC)
            os.fsync(fd)
        return False
    if head != MAGIC:
        raise JournalError(f"{path} is not a gmark journal")
    return True


def intact_records(data: bytes | mmap.mmap, path: Path) -> Iterator[tuple[bytes, bytes, int]]:
    """``(kind, payload, size)`` of each record after the magic, up to a torn last record
    (where it stops; the sizes add up to where the intact records end); damage before the
    last record is a :class:`JournalError`."""
    pos = len(MAGIC)
    while pos < len(data):
        end = pos + HEAD_SIZE
        if end > len(data):
            return  # torn header: the last write
        fields = data[pos:pos + FIELDS.size]
        (head_crc,) = struct.unpack_from("<I", data, pos + FIELDS.size)
        if zlib.crc32(fields) != head_crc:
            if not data[pos:].strip(b"\0"):
                return  # zero-filled tail of a torn write
            raise JournalError(f"{path} is damaged at byte {pos}")
        length, crc, kind = FIELDS.unpack(fields)
        payload = data[end:end + length]
        if len(payload) < length:
            return  # torn last record (its header is intact, so the length is right)
        if zlib.crc32(payload) != crc:
            if end + length == len(data):
                return  # the last record, torn
            raise JournalError(f"{path} is damaged at byte {pos}")
        size = end + length - pos
        yield kind, payload, size
        pos += size


def write_record(fd: int, record: bytes) -> int:
    """Append one record, all of it or (on an error) nothing; return where it starts."""
    start = os.lseek(fd, 0, os.SEEK_END)
    try:
        view = memoryview(record)
        while view:
            view = view[os.write(fd, view):]
    except OSError as exc:
        os.ftruncate(fd, start)  # no torn record left behind a later one
        raise StoreUnavailableError(f"cannot write the journal: {exc}") from exc
    return start
