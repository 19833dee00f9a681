"""Imports flow one way (STYLE.md): lower stages never import upper ones, and no module cycles."""

from __future__ import annotations

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "gmark_rdf"

#: package -> packages it must never import (directly or lazily inside functions)
FORBIDDEN: dict[str, tuple[str, ...]] = {
    "scene": ("kg", "rdf", "heads", "bench", "sim", "perception", "service", "cli"),
    # raw-format adapters may apply a perception model to ground truth, never the simulator
    "scene/adapters": ("kg", "rdf", "heads", "bench", "sim", "service", "cli"),
    "perception": ("sim", "rdf", "heads", "bench", "service", "cli"),
    "kg": ("rdf", "heads", "bench", "sim", "service", "cli"),
    "qa": ("kg", "rdf", "heads", "bench", "sim", "service", "cli"),
    "rdf": ("heads", "bench", "sim", "service", "cli"),
    "heads": ("bench", "sim", "service", "cli"),
    "bench": ("service", "cli"),
    "sim": ("heads", "bench", "service", "cli"),
    "comm": ("heads", "bench", "sim", "service", "cli"),
}


def _imports(path: Path) -> set[str]:
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return {m for m in out if m.startswith("gmark_rdf.")}


def _module(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def test_lower_stages_do_not_import_upper_ones() -> None:
    bad = []
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(PKG).as_posix()
        layer = max((k for k in FORBIDDEN if rel.startswith(k + "/")), key=len, default=None)
        if layer is None:
            continue
        for mod in _imports(path):
            top = mod.split(".")[1]
            if top in FORBIDDEN[layer]:
                bad.append(f"{_module(path)} imports {mod}")
    assert bad == []


def test_no_import_cycles_between_modules() -> None:
    graph = {_module(p): _imports(p) for p in PKG.rglob("*.py")}
    known = set(graph)

    def resolve(mod: str) -> str | None:
        while mod and mod not in known:
            mod = mod.rpartition(".")[0]
        return mod or None

    edges = {m: {r for d in deps if (r := resolve(d)) and r != m} for m, deps in graph.items()}
    # package __init__ re-exports are not cycles of their own
    cycles = sorted(
        f"{a} <-> {b}"
        for a, deps in edges.items()
        for b in deps
        if a < b and a in edges.get(b, set()) and not (a.endswith(b) or b.startswith(a))
    )
    assert cycles == []
