"""JSON Lines input (plain or gzip) with errors that name the file and line."""

from __future__ import annotations

import gzip
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from gmark_rdf.errors import InputError, Problem


def iter_json_lines(path: Path, *, what: str) -> Iterator[tuple[int, Any]]:
    """(0-based line index, decoded value) of every non-blank line of ``path``.

    ``what`` names a line's content for the error messages ("one frame object per line").
    """
    opener = gzip.open if path.name.endswith(".gz") else open
    try:
        with opener(path, "rt", encoding="utf-8-sig") as fh:
            for i, line in enumerate(fh):
                if not line.strip():
                    continue
                try:
                    yield i, json.loads(line)
                except json.JSONDecodeError as exc:
                    raise InputError(
                        f"{path}: line {i + 1} is not JSON",
                        [Problem(pointer=f"/{i}", found=line[:80], expected=what)],
                    ) from exc
    except FileNotFoundError as exc:
        raise InputError(f"{path}: no such file; pass an existing JSON Lines file") from exc
    except (OSError, EOFError, UnicodeDecodeError) as exc:
        raise InputError(f"{path} cannot be read as JSON Lines ({exc})") from exc
