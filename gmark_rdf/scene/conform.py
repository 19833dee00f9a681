"""A fast yes to "does this decoded JSON conform to the scene schema?", compiled from the schema.

``compile_conformance(schema)`` turns the JSON Schema of :mod:`gmark_rdf.scene.schema` into
nested Python checks that answer True only for a document the reference validator
(``jsonschema``, Draft 2020-12, as ``scene.parse`` explains a "no") accepts and whose numbers are
finite and text valid Unicode. It is the first test of ``scene.parse.check_scene_json``: on the
valid scenes a service or a benchmark parses, one pass over Python objects (~0.3 ms for a
V2V4Real frame with its history), where encoding the document to test its numbers and handing
it to jsonschema-rs took ~2.3 ms. A False is never an error by itself: the document then goes to
the earlier checks, which explain what is wrong, so every message stays what it was.

It is conservative where JSON Schema is subtle: only the exact Python types ``json.loads``
makes (``dict``, ``list``, ``str``, ``int``, ``float``; never ``bool`` as a number), numbers
within a double's range, ``const`` of the same type. A keyword it does not know makes
compiling fail, so the schema cannot grow a rule the fast path would skip.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping
from typing import Any

Check = Callable[[Any], bool]

_ANNOTATIONS = frozenset({"$schema", "$id", "title", "description"})
_MAX = 1.7976931348623157e308  # beyond a double's range, a JSON number is not plain
#: the JSON type a keyword applies to: a schema that names none is read as requiring it
_IMPLIED = {
    "properties": "object",
    "required": "object",
    "additionalProperties": "object",
    "items": "array",
    "minItems": "array",
    "maxItems": "array",
    "minimum": "number",
    "maximum": "number",
    "exclusiveMinimum": "number",
    "minLength": "string",
    "maxLength": "string",
    "pattern": "string",
}


def compile_conformance(schema: Mapping[str, Any]) -> Check:
    """A check that is True only for documents valid against ``schema`` (see the module)."""
    unknown = set(schema) - _ANNOTATIONS - set(_IMPLIED) - {"type", "enum", "const"}
    if unknown:
        raise ValueError(f"the fast scene check does not know the keyword(s) {sorted(unknown)}")
    checks: list[Check] = []
    if "enum" in schema:
        checks.append(_enum(schema["enum"]))
    if "const" in schema:
        want = schema["const"]
        checks.append(lambda v: type(v) is type(want) and v == want)
    kinds = {_IMPLIED[k] for k in schema if k in _IMPLIED}
    if "type" in schema:
        kinds.add(str(schema["type"]))
    if len(kinds) > 1:
        raise ValueError(f"the fast scene check needs one type per schema, got {sorted(kinds)}")
    if kinds:
        checks.insert(0, _typed(kinds.pop(), schema))
    if not checks:  # anything goes: NaN or a lone surrogate too, which the contract refuses
        raise ValueError("the fast scene check needs every schema to state a type, enum or const")
    if len(checks) == 1:
        return checks[0]
    return lambda v: all(c(v) for c in checks)


def _typed(kind: str, schema: Mapping[str, Any]) -> Check:
    if kind == "object":
        return _object(schema)
    if kind == "array":
        return _array(schema)
    lo, hi = schema.get("minimum", -_MAX), schema.get("maximum", _MAX)
    if kind == "number":
        lo, hi = max(lo, -_MAX), min(hi, _MAX)  # finite: NaN fails both comparisons
        above = schema.get("exclusiveMinimum")
        if above is None:
            return lambda v: (type(v) is float or type(v) is int) and lo <= v <= hi
        return lambda v: (type(v) is float or type(v) is int) and lo <= v <= hi and v > above
    if kind == "string":
        lo_n, hi_n = schema.get("minLength", 0), schema.get("maxLength", _MAX)
        search = re.compile(schema.get("pattern", "")).search  # jsonschema's reading: re.search
        return lambda v: (
            type(v) is str
            and lo_n <= len(v) <= hi_n
            and (v.isascii() or encodable(v))
            and search(v) is not None
        )
    raise ValueError(f"the fast scene check does not know the type {kind!r}")


def encodable(text: str) -> bool:
    """Valid Unicode text: no lone surrogates (UTF-8 can encode it)."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def _object(schema: Mapping[str, Any]) -> Check:
    if schema.get("additionalProperties", True) is not False:  # open: any name, any value
        raise ValueError("the fast scene check needs objects with additionalProperties: false")
    props = {k: compile_conformance(s) for k, s in schema.get("properties", {}).items()}
    required = frozenset(schema.get("required", ()))
    names = frozenset(props)

    def check(v: Any) -> bool:
        if type(v) is not dict or not names.issuperset(v) or not required.issubset(v):
            return False
        for k, item in v.items():  # noqa: SIM110 (a loop: ~30% faster than all() here)
            if not props[k](item):
                return False
        return True

    return check


def _array(schema: Mapping[str, Any]) -> Check:
    if "items" not in schema:  # any items: NaN too
        raise ValueError("the fast scene check needs arrays with an items schema")
    item = compile_conformance(schema["items"])
    lo, hi = schema.get("minItems", 0), schema.get("maxItems", _MAX)
    return lambda v: type(v) is list and lo <= len(v) <= hi and all(map(item, v))


def _enum(options: list[Any]) -> Check:
    if not all(type(o) is str for o in options):
        raise ValueError("the fast scene check knows enums of strings only")
    allowed = frozenset(options)
    return lambda v: type(v) is str and v in allowed
