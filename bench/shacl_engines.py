"""Per-scene SHACL validation time of each installed engine, pyshacl (the reference) first.

    python bench/shacl_engines.py [--objects 8 21] [--reps 7] [--level core]

Scenes come from ``bench/load.py``'s ``make_scene`` (8 objects ≈ 620 triples, 21 ≈ 1,400).
Each repetition runs every engine once per scene, interleaved, so a load change hits all
engines alike; the time is ``validate_quads`` end to end (quads in, typed report out,
conversion included). Prints medians, the ratio to pyshacl and the load average, as JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from load import make_scene

from gmark_rdf.pipeline import build_scene_graph
from gmark_rdf.rdf.shacl import available_engines, validate_quads


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", type=int, nargs="+", default=[8, 21])
    ap.add_argument("--reps", type=int, default=7, help="interleaved repetitions")
    ap.add_argument("--inner", type=int, default=3, help="validations per timing")
    ap.add_argument("--level", choices=("core", "full"), default="core")
    args = ap.parse_args(argv)
    engines = available_engines()
    load_before = os.getloadavg()
    rows = []
    for objects in args.objects:
        quads = build_scene_graph(make_scene(f"bench/{objects}", objects, 1)).quads
        conforms = {e: validate_quads(quads, args.level, engine=e).conforms for e in engines}
        times: dict[str, list[float]] = {e: [] for e in engines}
        for _ in range(args.reps):
            for e in engines:
                t0 = time.perf_counter()
                for _ in range(args.inner):
                    validate_quads(quads, args.level, engine=e)
                times[e].append((time.perf_counter() - t0) / args.inner * 1e3)
        med = {e: statistics.median(v) for e, v in times.items()}
        rows.append({"triples": len(quads), "objects": objects, "conforms": conforms,
                     "median_ms": {e: round(m, 2) for e, m in med.items()},
                     "min_ms": {e: round(min(v), 2) for e, v in times.items()},
                     "speedup_vs_pyshacl": {e: round(med["pyshacl"] / m, 1)
                                            for e, m in med.items()}})
    print(json.dumps({"level": args.level, "engines": engines, "reps": args.reps,
                      "inner": args.inner, "cpus": os.cpu_count(),
                      "loadavg_before": load_before, "loadavg_after": os.getloadavg(),
                      "scenes": rows}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
