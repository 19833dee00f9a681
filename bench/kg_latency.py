"""Per-stage latency of the KG pipeline and Q1–Q4, against the same queries on plain rdflib.

Usage:  python bench/kg_latency.py [--scenes 200] [--seed 0] [--rdflib-scenes 20]

Scenes: seeded random road scenes (gmark_rdf.scene.random) sized like V2V4Real (2 CAVs, 3–25
detections each) and one 6-CAV scene with ~700 detections. Timings are medians per scene on one
core (single-threaded Python), measured after one warm-up pass; the ratio columns compare, in the
same run, the same SPARQL files on pyoxigraph against rdflib's in-memory engine.
"""

from __future__ import annotations

import argparse
import random
import statistics
import time
from collections.abc import Callable
from typing import Any

import pyoxigraph as ox
import rdflib

from gmark_rdf.heads.retrieval import QUERY_FILES, TASKS, answer_all_from_store, answer_from_kg
from gmark_rdf.kg import build_kg_timed
from gmark_rdf.rdf import iri
from gmark_rdf.rdf.materialize import to_quads
from gmark_rdf.rdf.shacl import to_rdflib_graph
from gmark_rdf.rdf.sparql import load_query
from gmark_rdf.rdf.store import OxigraphStore
from gmark_rdf.scene import parse_scene
from gmark_rdf.scene.random import random_scene


def v2v4real_sized(seed: int) -> dict[str, Any]:
    rng = random.Random(seed)
    return random_scene(seed, 2, rng.randint(4, 30), p_detect=0.7)


def six_agent(seed: int) -> dict[str, Any]:
    return random_scene(seed, 6, 160, p_detect=0.72, span_m=(-100.0, 200.0))


def _ms(fn: Callable[[], Any]) -> tuple[Any, float]:
    t0 = time.perf_counter()
    out = fn()
    return out, (time.perf_counter() - t0) * 1e3


def measure(raw: dict[str, Any]) -> dict[str, float]:
    scene, parse_ms = _ms(lambda: parse_scene(raw))
    (kg, stages), kg_ms = _ms(lambda: build_kg_timed(scene))
    _, answer_ms = _ms(lambda: [answer_from_kg(kg, t) for t in TASKS])
    quads, mat_ms = _ms(lambda: to_quads(kg))

    def store_and_answer() -> None:
        store = OxigraphStore()
        store.put_scene(scene.scene_id, quads)
        answer_all_from_store(store, scene.scene_id, scene.ego.agent_id, TASKS)

    _, sparql_ms = _ms(store_and_answer)
    return {
        "observations": float(len(kg.evidence.observations)),
        "hypotheses": float(len(kg)),
        "triples": float(len(quads)),
        "parse_ms": parse_ms,
        **stages.to_dict(),
        "answers_memory_ms": answer_ms,
        "kg_plus_answers_ms": kg_ms + answer_ms,
        "materialize_ms": mat_ms,
        "store_sparql_answers_ms": sparql_ms,
        "rdf_total_ms": kg_ms + mat_ms + sparql_ms,
    }


def query_ratio(raw: dict[str, Any]) -> tuple[float, float]:
    """Q1–Q4 SPARQL time (ms) on pyoxigraph vs rdflib for one scene graph, same query files."""
    scene = parse_scene(raw)
    kg, _ = build_kg_timed(scene)
    quads = to_quads(kg)
    sid = scene.scene_id
    ego = scene.ego.agent_id
    store = ox.Store()
    store.extend(quads)
    graph = to_rdflib_graph(quads)
    ds = rdflib.Dataset()
    ds.graph(rdflib.URIRef(iri.scene_graph_iri(sid))).__iadd__(graph)
    ox_b = {
        "scene": ox.NamedNode(iri.scene_graph_iri(sid)),
        "asker": ox.NamedNode(iri.agent_iri(sid, ego)),
        "radius": ox.Literal(10.0),
        "minConfidence": ox.Literal(0.3),
    }
    rl_b = {
        k: rdflib.URIRef(v.value) if isinstance(v, ox.NamedNode) else rdflib.Literal(float(v.value))
        for k, v in ox_b.items()
    }
    texts = [load_query(QUERY_FILES[t]) for t in TASKS]
    t0 = time.perf_counter()
    ox_rows = [
        len(
            list(
                store.query(
                    q, substitutions={ox.Variable(k): v for k, v in ox_b.items() if f"?{k}" in q}
                )
            )
        )
        for q in texts
    ]
    t1 = time.perf_counter()
    rl_rows = [
        len(list(ds.query(q, initBindings={k: v for k, v in rl_b.items() if f"?{k}" in q})))
        for q in texts
    ]
    t2 = time.perf_counter()
    if ox_rows != rl_rows:
        print(f"  note: row counts differ on {sid}: oxigraph {ox_rows} vs rdflib {rl_rows}")
    return (t1 - t0) * 1e3, (t2 - t1) * 1e3


def _p90(vals: list[float]) -> float:
    return sorted(vals)[int(0.9 * (len(vals) - 1))]


def report(name: str, rows: list[dict[str, float]]) -> None:
    print(f"\n{name}: {len(rows)} scenes, median per scene")
    for key in rows[0]:
        vals = [r[key] for r in rows]
        print(f"  {key:26s} {statistics.median(vals):10.3f}   (p90 {_p90(vals):.3f})")


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--scenes", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rdflib-scenes", type=int, default=20)
    args = ap.parse_args()
    small = [v2v4real_sized(args.seed + k) for k in range(args.scenes)]
    big = [six_agent(args.seed + k) for k in range(max(5, args.scenes // 20))]
    for raw in small[:10] + big[:1]:  # warm-up: imports, query caches
        measure(raw)
    small_rows = [measure(r) for r in small]
    big_rows = [measure(r) for r in big]
    report("V2V4Real-sized (2 CAVs, 3-25 detections each)", small_rows)
    report("6 CAVs, ~700 detections", big_rows)
    ratios = [query_ratio(r) for r in small[: args.rdflib_scenes]]
    ox_ms = statistics.median(r[0] for r in ratios)
    rl_ms = statistics.median(r[1] for r in ratios)
    print(
        f"\nQ1-Q4 SPARQL on the same scene graphs ({len(ratios)} scenes): "
        f"pyoxigraph {ox_ms:.3f} ms,"
        f" rdflib in-memory {rl_ms:.3f} ms, ratio rdflib/pyoxigraph = {rl_ms / ox_ms:.1f}x"
    )
    med = lambda rows, k: statistics.median(r[k] for r in rows)  # noqa: E731
    print("\ntargets (median per scene, one core):")
    print(
        f"  in-memory KG + Q1-Q4   {med(small_rows, 'kg_plus_answers_ms'):.3f} ms  (target <= 0.7; "
        "G-MARK public code 1.37)"
    )
    print(f"  + RDF + SPARQL answers {med(small_rows, 'rdf_total_ms'):.3f} ms  (target <= 3)")
    print(
        f"  6-CAV scene KG + Q1-Q4 {med(big_rows, 'kg_plus_answers_ms'):.3f} ms  (target <= 30;"
        " G-MARK 275)"
    )


if __name__ == "__main__":
    main()
