"""The error hierarchy. One root, a few meaningful kinds; messages say what to do next.

The CLI maps these to exit codes and the service to HTTP statuses, each in exactly one place.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True, slots=True, kw_only=True)
class Problem:
    """One thing wrong with an input: where (JSON pointer), what was found, what is accepted."""

    pointer: str
    found: str
    expected: str

    def to_dict(self) -> dict[str, str]:
        return {"pointer": self.pointer, "found": self.found, "expected": self.expected}


class GmarkError(Exception):
    """Root of every error gmark-rdf raises on purpose."""


class InputError(GmarkError):
    """The user's input is wrong. Carries the list of problems; nothing was stored."""

    def __init__(self, message: str, problems: list[Problem] | None = None) -> None:
        super().__init__(message)
        self.problems: list[Problem] = list(problems or [])

    def to_dict(self) -> dict[str, Any]:
        return {"error": str(self), "problems": [p.to_dict() for p in self.problems]}


class SceneError(InputError):
    """A scene JSON broke the contract of SCENE_FORMAT.md (version 1)."""


class MessageError(InputError):
    """A V2X evidence message (gmark_rdf/comm) or a set of them was refused: truncated,
    oversized, of another version or malformed; or a scene value a message cannot carry."""


class MediaTypeError(InputError):
    """A request body is evidently in the other format than its Content-Type says (a message
    set sent as a scene JSON, or the reverse); the message says which type to send."""


class QueryError(InputError):
    """A SPARQL query was refused (syntax, forbidden operation) or its bindings were wrong."""


class NotFoundError(GmarkError):
    """A scene, hypothesis or task that was asked for does not exist."""


class QueryLimitError(GmarkError):
    """A query ran past its time limit or row cap and was cut off."""


class StoreUnavailableError(GmarkError):
    """The triple store cannot be reached now; retry later. Nothing was lost."""


class StoredGraphError(GmarkError):
    """A stored scene graph does not follow the gmark model (e.g. a SPARQL update changed it),
    so it cannot be answered from; its validation report says what is wrong."""


#: what a stored graph lacks when no CAV of it is the ego with an id (an update removed it)
NO_EGO = "names no ego vehicle (a gmark:EgoVehicle with its gmark:agentId)"


def stored_graph_error(scene_id: str, what: str) -> StoredGraphError:
    """The error of scene ``scene_id``'s stored graph, which ``what`` (e.g. "does not follow the
    gmark model (...)"), pointing at its validation report."""
    return StoredGraphError(
        f"the stored graph of scene {scene_id!r} {what}; "
        f"GET /kg/{scene_id}/validation says what is wrong"
    )


@contextmanager
def reading_stored_graph(scene_id: str) -> Iterator[None]:
    """Values read from a stored scene graph: one the gmark model does not allow (a literal that
    is no number, a missing property) is a :class:`StoredGraphError` naming the scene."""
    try:
        yield
    except (KeyError, ValueError, TypeError, AttributeError, ArithmeticError) as exc:
        raise stored_graph_error(
            scene_id, f"does not follow the gmark model ({type(exc).__name__}: {exc})"
        ) from exc


class ConfigError(GmarkError):
    """A configuration value is out of its accepted range."""


class ModelsUnavailableError(GmarkError):
    """Learned heads were asked for, but no usable model file is installed for them (missing,
    or trained with other feature code); the rule heads (``heads=rules``) still answer."""
