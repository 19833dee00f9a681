"""Per-stage latency of the KG pipeline and Q1–Q4, against the same queries on plain rdflib.

Usage:  python bench/kg_latency.py [--scenes 200] [--seed 0] [--rdflib-scenes 20]
        python bench/kg_latency.py --compare-with REV [--rounds 7]

Scenes:
* ``sim``: V2V4Real-sized 2-CAV scenes from the simulator, whose defaults are calibrated to the
  V2V4Real train ground truth (objects per frame, distances, visibility shares), with the
  ``realistic`` detection profile: a seeded kit of 4 scenes x 120 frames, every 4th frame;
* ``real`` (when ../shared/data/v2v4real_gt is present): real V2V4Real train frames, each CAV's
  observations = the ground-truth boxes in its annotation list (partner pose estimated, see
  gmark_rdf/scene/adapters/real_kit.py), every 25th frame;
* ``6cav``: seeded random road scenes (gmark_rdf.scene.random) with 6 CAVs and ~700 detections.
Timings are medians per scene on one core (single-threaded Python), after a warm-up pass; the
ratio compares, in the same run, the same SPARQL files on pyoxigraph and on rdflib in memory.
The RDF target is per triple (≤ 1 ms + 2.5 µs per triple for KG + RDF + store + SPARQL Q1–Q4):
the script prints the least-squares fit a + b·triples over the 2-CAV scenes and how many meet it.

``--compare-with REV`` measures the working tree against the package at git revision REV
(``git archive`` into a temporary directory): two worker processes, pinned to the same CPU, parse
the same scenes and take turns every ``CHUNK_SCENES`` scenes, so machine load falls on both alike
(taking turns by whole rounds, and on whichever CPU each landed, an A/A run of identical trees
gave 0.84-1.13; by chunks on one CPU 0.98-1.05); the time is each worker's own CPU time
(``time.thread_time``), which other processes' time slices do not inflate. Per scene it
times three steps: the in-memory path (KG + Q1–Q4), writing the N-Triples (``to_text``) and
ingesting them into an in-memory Oxigraph store (``put_scene``); it prints both medians per
scene and their ratio, per set and step, with the median triple counts.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pyoxigraph as ox
import rdflib

from gmark_rdf.heads.retrieval import TASKS, answer_all_from_kg, answer_all_from_store
from gmark_rdf.kg import build_kg_timed
from gmark_rdf.rdf import iri
from gmark_rdf.rdf.materialize import text_quads, to_text
from gmark_rdf.rdf.shacl import to_rdflib_graph
from gmark_rdf.rdf.sparql import load_query
from gmark_rdf.rdf.store import OxigraphStore
from gmark_rdf.scene import parse_scene
from gmark_rdf.scene.random import random_scene


def sim_scenes(
    seed: int, n_scenes: int = 4, n_frames: int = 120, step: int = 4
) -> list[dict[str, Any]]:
    from gmark_rdf.perception.detection import get_profile
    from gmark_rdf.sim.kit import generate_kit, iter_kit_records
    from gmark_rdf.sim.to_scene import frame_to_scene

    with tempfile.TemporaryDirectory() as tmp:
        generate_kit(out_dir=Path(tmp), n_scenes=n_scenes, n_frames=n_frames, seed=seed,
                     val_fraction=0.0)
        records = list(iter_kit_records(Path(tmp) / "train.jsonl.gz"))
    by_scene: dict[int, list[dict[str, Any]]] = {}
    for r in records:
        by_scene.setdefault(r["scene_index"], []).append(r)
    profile = get_profile("realistic")
    return [frame_to_scene(frames, t, profile=profile, seed=seed)
            for frames in by_scene.values() for t in range(0, len(frames) - 30, step)]


def real_scenes(step: int = 25) -> list[dict[str, Any]]:
    from gmark_rdf.errors import InputError
    from gmark_rdf.perception.detection import get_profile
    from gmark_rdf.scene.adapters.real_kit import iter_real_frames, real_frame_to_scene

    out = []
    try:
        for k, rec in enumerate(iter_real_frames()):
            if k % step == 0 and rec.get("visibility_method") != "unavailable":
                try:
                    out.append(real_frame_to_scene(rec, profile=get_profile("oracle")))
                except InputError:
                    continue
    except InputError:
        return []
    return out


def six_agent(seed: int) -> dict[str, Any]:
    return random_scene(seed, 6, 160, p_detect=0.72, span_m=(-100.0, 200.0))


def _ms(fn: Callable[[], Any]) -> tuple[Any, float]:
    t0 = time.perf_counter()
    out = fn()
    return out, (time.perf_counter() - t0) * 1e3


def measure(raw: dict[str, Any]) -> dict[str, float]:
    scene, parse_ms = _ms(lambda: parse_scene(raw))
    (kg, stages), kg_ms = _ms(lambda: build_kg_timed(scene))
    _, answer_ms = _ms(lambda: answer_all_from_kg(kg, scene.ego.agent_id, TASKS))
    text, mat_ms = _ms(lambda: to_text(kg))

    def store_and_answer() -> None:
        store = OxigraphStore()
        store.put_scene(scene.scene_id, text)
        answer_all_from_store(store, scene.scene_id, scene.ego.agent_id, TASKS)

    _, sparql_ms = _ms(store_and_answer)
    return {
        "observations": float(len(kg.evidence.observations)),
        "hypotheses": float(len(kg)),
        "triples": float(text.triples),
        "parse_ms": parse_ms,
        **stages.to_dict(),
        "answers_memory_ms": answer_ms,
        "kg_plus_answers_ms": kg_ms + answer_ms,
        "materialize_ms": mat_ms,
        "store_sparql_answers_ms": sparql_ms,
        "rdf_total_ms": kg_ms + mat_ms + sparql_ms,
    }


def query_ratio(raw: dict[str, Any]) -> tuple[float, float]:
    """Time (ms) of the Q1–Q4 heads' SPARQL queries (boxes, agents) on pyoxigraph vs rdflib
    for one scene graph, same query files."""
    scene = parse_scene(raw)
    kg, _ = build_kg_timed(scene)
    quads = text_quads(to_text(kg))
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
    }
    rl_b = {
        k: rdflib.URIRef(v.value) if isinstance(v, ox.NamedNode) else rdflib.Literal(float(v.value))
        for k, v in ox_b.items()
    }
    texts = [load_query(name) for name in ("boxes", "agents")]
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
    ap.add_argument("--scenes", type=int, default=200, help="at most this many per set")
    ap.add_argument("--big", type=int, default=10, help="how many 6-CAV scenes")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rdflib-scenes", type=int, default=20)
    ap.add_argument("--compare-with", metavar="REV",
                    help="A/B KG + Q1-Q4, writing and ingest against git revision REV (see above)")
    ap.add_argument("--rounds", type=int, default=7, help="rounds per side of --compare-with")
    ap.add_argument("--memory-worker", metavar="SCENES_JSON", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.memory_worker:
        memory_worker(args.memory_worker)
        return
    sets = {"sim": sim_scenes(args.seed)[: args.scenes], "real": real_scenes()[: args.scenes],
            "6cav": [six_agent(args.seed + k) for k in range(args.big)]}
    if args.compare_with:
        compare_with(args.compare_with, {k: v for k, v in sets.items() if v}, args.rounds)
        return
    for raw in sets["sim"][:10] + sets["6cav"][:1]:  # warm-up: imports, query caches
        measure(raw)
    rows = {name: [measure(r) for r in raws] for name, raws in sets.items() if raws}
    titles = {"sim": "simulated, V2V4Real-calibrated (2 CAVs, realistic detections)",
              "real": "real V2V4Real train frames (2 CAVs, GT boxes as detections)",
              "6cav": "6 CAVs, ~700 detections (random road scenes)"}
    for name, r in rows.items():
        report(titles[name], r)
    if "real" not in rows:
        print("\n(real V2V4Real frames skipped: ../shared/data/v2v4real_gt not found)")
    small_rows = rows["sim"] + rows.get("real", [])
    big_rows = rows["6cav"]
    small = sets["sim"]
    ratios = [query_ratio(r) for r in small[: args.rdflib_scenes]]
    ox_ms = statistics.median(r[0] for r in ratios)
    rl_ms = statistics.median(r[1] for r in ratios)
    print(
        f"\nQ1-Q4 SPARQL on the same scene graphs ({len(ratios)} scenes): "
        f"pyoxigraph {ox_ms:.3f} ms,"
        f" rdflib in-memory {rl_ms:.3f} ms, ratio rdflib/pyoxigraph = {rl_ms / ox_ms:.1f}x"
    )
    med = lambda rows, k: statistics.median(r[k] for r in rows)  # noqa: E731
    print(f"\ntargets (median per scene over sim + real, {len(small_rows)} scenes; one core):")
    print(
        f"  in-memory KG + Q1-Q4   {med(small_rows, 'kg_plus_answers_ms'):.3f} ms  (G-MARK public"
        " code 1.37)"
    )
    a, b = fit_per_triple(small_rows)
    met = sum(r["rdf_total_ms"] <= RDF_BOUND_MS + RDF_BOUND_MS_PER_TRIPLE * r["triples"]
              for r in small_rows)
    print(
        f"  + RDF + SPARQL answers {med(small_rows, 'rdf_total_ms'):.3f} ms = fit {a:.2f} ms +"
        f" {b * 1e3:.2f} us/triple (target <= {RDF_BOUND_MS:g} ms +"
        f" {RDF_BOUND_MS_PER_TRIPLE * 1e3:g} us/triple: met on {met} of {len(small_rows)} scenes)"
    )
    print(
        f"  6-CAV scene KG + Q1-Q4 {med(big_rows, 'kg_plus_answers_ms'):.3f} ms  (target <= 30;"
        " G-MARK 275)"
    )


RDF_BOUND_MS = 1.0
RDF_BOUND_MS_PER_TRIPLE = 0.0025


def fit_per_triple(rows: list[dict[str, float]]) -> tuple[float, float]:
    """Least-squares ``rdf_total_ms ≈ a + b · triples`` over ``rows``: (a ms, b ms per triple)."""
    xs = [r["triples"] for r in rows]
    ys = [r["rdf_total_ms"] for r in rows]
    mx, my = statistics.fmean(xs), statistics.fmean(ys)
    sxx = sum((x - mx) ** 2 for x in xs)
    b = sum((x - mx) * (y - my) for x, y in zip(xs, ys, strict=True)) / sxx if sxx else 0.0
    return my - b * mx, b


# ------------------------------------------------------- --compare-with: in-memory A/B by rounds


STEPS = ("kg_answers", "write", "ingest")
_PIN_CPU_ENV = "GMARK_BENCH_PIN_CPU"
_CAN_PIN = hasattr(os, "sched_setaffinity")


def memory_worker(scenes_path: str) -> None:
    """Worker of --compare-with: per line ``SET START STOP`` on stdin, those scenes once, printed
    as JSON {step: [CPU ms per scene]} (``STEPS``, plus ``triples``). Uses only API the older
    revisions have too."""
    from gmark_rdf.heads.retrieval import TASKS, answer_all_from_kg
    from gmark_rdf.kg import build_kg_timed
    from gmark_rdf.rdf.materialize import to_text
    from gmark_rdf.rdf.store import OxigraphStore
    from gmark_rdf.scene import parse_scene

    cpu = os.environ.get(_PIN_CPU_ENV)
    if cpu is not None:
        os.sched_setaffinity(0, {int(cpu)})
    with open(scenes_path) as f:
        sets = {k: [parse_scene(r) for r in v] for k, v in json.load(f).items()}

    def run(name: str, start: int, stop: int) -> dict[str, list[float]]:
        times: dict[str, list[float]] = {k: [] for k in (*STEPS, "triples")}
        for scene in sets[name][start:stop]:
            t0 = time.thread_time()
            kg, _ = build_kg_timed(scene)
            answer_all_from_kg(kg, scene.ego.agent_id, TASKS)
            t1 = time.thread_time()
            text = to_text(kg)
            t2 = time.thread_time()
            OxigraphStore().put_scene(scene.scene_id, text)
            t3 = time.thread_time()
            for step, ms in zip(STEPS, (t1 - t0, t2 - t1, t3 - t2), strict=True):
                times[step].append(ms * 1e3)
            times["triples"].append(float(text.triples))
        return times

    for name, scenes in sets.items():  # warm-up
        run(name, 0, len(scenes))
    print("ready", flush=True)
    for line in sys.stdin:
        name, start, stop = line.split()
        print(json.dumps(run(name, int(start), int(stop))), flush=True)


CHUNK_SCENES = 4  # the workers take turns every this many scenes


def compare_with(rev: str, sets: dict[str, list[dict[str, Any]]], rounds: int) -> None:
    root = Path(__file__).resolve().parents[1]
    with tempfile.TemporaryDirectory() as tmp:
        archive = subprocess.run(["git", "-C", str(root), "archive", rev, "gmark_rdf"],
                                 check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
        scenes_path = Path(tmp) / "scenes.json"
        scenes_path.write_text(json.dumps(sets))
        cmd = [sys.executable, str(Path(__file__).resolve()), "--memory-worker", str(scenes_path)]
        # both workers on one CPU: on a shared machine (hyperthread siblings, a job pinned to a
        # core) a worker that happens to land on the busier CPU pays more CPU time for the same
        # work; pinned, they take turns on the same one
        pin = {_PIN_CPU_ENV: str(max(os.sched_getaffinity(0)))} if _CAN_PIN else {}

        def spawn(pythonpath: str) -> subprocess.Popen[str]:
            env = {**os.environ, "PYTHONPATH": pythonpath, **pin}
            return subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                    text=True, env=env)

        workers = {rev: spawn(tmp), "working tree": spawn(str(root))}
        for w in workers.values():
            assert w.stdout is not None and w.stdout.readline().strip() == "ready"
        # times[worker][set][step]: per round, per scene
        times = {k: {n: {s: [[] for _ in range(rounds)] for s in (*STEPS, "triples")}
                     for n in sets} for k in workers}
        turn = 0
        for r in range(rounds):
            for name, raws in sets.items():
                for start in range(0, len(raws), CHUNK_SCENES):
                    turn += 1
                    for who in list(workers)[:: 1 if turn % 2 else -1]:  # alternate who goes first
                        w = workers[who]
                        assert w.stdin is not None and w.stdout is not None
                        w.stdin.write(f"{name} {start} {start + CHUNK_SCENES}\n")
                        w.stdin.flush()
                        for step, ms in json.loads(w.stdout.readline()).items():
                            times[who][name][step][r].extend(ms)
        for w in workers.values():
            assert w.stdin is not None
            w.stdin.close()
            w.wait()
    load = os.getloadavg()
    print(f"CPU ms per scene (median over scenes of the median of {rounds} rounds; the workers "
          f"take turns every {CHUNK_SCENES} scenes{', on one CPU' if pin else ''}); load average "
          f"{load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    old, new = times[rev], times["working tree"]
    for name in sets:
        tri_old = statistics.median(old[name]["triples"][0])
        tri_new = statistics.median(new[name]["triples"][0])
        print(f"  {name:5s} {len(sets[name]):4d} scenes, median triples {rev}: {tri_old:.0f}"
              f"  working tree: {tri_new:.0f}")
        for step in STEPS:
            mo, mn = (statistics.median(statistics.median(t) for t in zip(*side[name][step],
                                                                          strict=True))
                      for side in (old, new))
            print(f"    {step:10s} {rev}: {mo:.3f}  working tree: {mn:.3f}  ratio {mn / mo:.3f}")


if __name__ == "__main__":
    main()
