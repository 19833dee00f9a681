"""JSON (Lines) input, plain or gzip (by its magic bytes), a UTF-8 BOM dropped, with errors
that name the file and line."""

from __future__ import annotations

import gzip
import json
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

from gmark_rdf.errors import InputError, Problem


@contextmanager
def open_text(path: Path, *, what: str) -> Iterator[IO[str]]:
    """``path`` as UTF-8 text; read errors (no file, a folder, bad gzip or UTF-8) are
    :class:`InputError`s naming the file and ``what`` it should hold."""
    try:
        with open(path, "rb") as raw:
            gzipped = raw.read(2) == b"\x1f\x8b"
        opener = gzip.open if gzipped else open
        with opener(path, "rt", encoding="utf-8-sig") as fh:
            yield fh
    except FileNotFoundError as exc:
        raise InputError(f"{path}: no such file; pass an existing {what}") from exc
    except (OSError, EOFError, UnicodeDecodeError) as exc:
        raise InputError(f"{path} cannot be read as {what} ({exc})") from exc


def json_lines(lines: Iterable[str], path: Path, *, what: str) -> Iterator[tuple[int, Any]]:
    """(0-based line index, decoded value) of every non-blank line; ``what`` names a line's
    content for the error messages ("one frame object per line")."""
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            value = json.loads(line)
        # ValueError: also an integer past 4,300 digits; RecursionError: nested too deeply
        except (ValueError, RecursionError) as exc:
            raise InputError(
                f"{path}: line {i + 1} is not JSON",
                [Problem(pointer=f"/{i}", found=line[:80], expected=what)],
            ) from exc
        yield i, value


def iter_json_lines(path: Path, *, what: str) -> Iterator[tuple[int, Any]]:
    """:func:`json_lines` of a JSON Lines file, streamed."""
    with open_text(path, what="JSON Lines file") as fh:
        yield from json_lines(fh, path, what=what)


def read_text(path: Path, *, what: str) -> str:
    with open_text(path, what=what) as fh:
        return fh.read()
