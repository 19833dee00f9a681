"""Time to answer all nine nodes (NQ1–NQ9) of one scene with the learned heads, in one run.

    python bench/heads_latency.py --bench DIR [--models DIR] [--method gmark] [--frames 100]

For each (frame, asker) of a ``gmark bench make`` folder: the scene's KG for the asker's
questions (parse + KG, ``bench.baselines.build_method_view``) and the nine answers in chain order
(``heads.chain.answer_chain``), timed apart, one core. Prints the medians and p90 per (frame,
asker) and per scene (both askers), for the rule heads and the learned heads side by side, with
the load average (the machine may be shared: compare the two columns, measured in turn), in wall
time and in this thread's CPU time (``time.thread_time``: what waiting for a shared core does
not inflate). The views of one scene share its parse and its asker-independent KG work
(``build_method_view(parsed=...)``), as ``gmark bench run`` builds them. ``parse_scene`` alone
(validation and the canonical scene) is printed too: it is part of the first asker's ``kg_ms``
and of the scene's time.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

from gmark_rdf.bench.baselines import build_method_view
from gmark_rdf.bench.records import load_questions
from gmark_rdf.bench.run import ASKER_AGENT, bench_config, load_manifest
from gmark_rdf.heads import control
from gmark_rdf.heads.chain import answer_chain
from gmark_rdf.heads.learned.model_file import default_model_path, load_models
from gmark_rdf.heads.objects import MethodView
from gmark_rdf.scene import parse_scene
from gmark_rdf.scene.model import Scene


def _viewer(
    raw: dict[str, object],
    parsed: Scene,
    method: str,
    asker: str,
    views: dict[tuple[object, ...], MethodView],
    kg_ms: list[float],
) -> Callable[[str], MethodView]:
    """``answer_chain``'s view_for, as ``gmark bench run`` builds views, timing them
    (``kg_ms``: [wall, thread])."""

    def view_for(question: str) -> MethodView:
        loc = control.parse_asker_location(question)
        plan = control.parse_asker_plan(question)
        k = (loc, None if plan is None else plan.round(2).tobytes())
        if k not in views:
            t0, c0 = time.perf_counter(), time.thread_time()
            views[k] = build_method_view(
                raw, method, asker_id=asker, asker_xy=loc, asker_plan=plan, parsed=parsed
            )
            kg_ms[0] += (time.perf_counter() - t0) * 1e3
            kg_ms[1] += (time.thread_time() - c0) * 1e3
        return views[k]

    return view_for


def _p90(v: list[float]) -> float:
    return sorted(v)[int(0.9 * (len(v) - 1))]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bench", required=True, type=Path)
    ap.add_argument("--models", type=Path, help="model folder (default: the shipped models)")
    ap.add_argument("--method", default="gmark")
    ap.add_argument("--frames", type=int, default=100, help="frames to time (default 100)")
    args = ap.parse_args(argv)
    manifest = load_manifest(args.bench)
    files = {
        (s["scenario_index"], s["local_timestamp_index"]): s["file"] for s in manifest["scenes"]
    }
    groups: dict[tuple[int, int], dict[str, dict[int, str]]] = {}
    for r in load_questions(args.bench / manifest["questions"]):
        groups.setdefault((r.scenario_index, r.local_timestamp_index), {}).setdefault(
            r.asker_cav_id, {}
        )[r.node] = r.question
    keys = sorted(groups)[: args.frames]
    path = (args.models or default_model_path(args.method, "official").parent) / (
        f"{args.method}-official.json"
    )
    configs = {
        "rules": bench_config(),
        "learned": bench_config(heads="learned", models=load_models(path)),
    }
    load_before = os.getloadavg()
    names = ("kg_ms", "heads_ms", "scene_ms")
    times: dict[str, dict[str, list[float]]] = {k: {m: [] for m in names} for k in configs}
    cpu: dict[str, dict[str, list[float]]] = {k: {m: [] for m in names} for k in configs}
    parse_ms: list[list[float]] = [[], []]  # wall, thread CPU: parse_scene alone, per scene
    for key in keys:
        raw = json.loads((args.bench / files[key]).read_text(encoding="utf-8"))
        for kind, cfg in configs.items():  # in turn, so load affects both alike
            t_scene, c_scene = time.perf_counter(), time.thread_time()
            parsed = parse_scene(raw)
            # parsing counts as evidence (of the first asker's views)
            kg_ms = [(time.perf_counter() - t_scene) * 1e3, (time.thread_time() - c_scene) * 1e3]
            parse_ms[0].append(kg_ms[0])
            parse_ms[1].append(kg_ms[1])
            for asker, questions in sorted(groups[key].items()):
                views: dict[tuple[object, ...], MethodView] = {}
                t0, c0 = time.perf_counter(), time.thread_time()
                answer_chain(
                    questions,
                    _viewer(raw, parsed, args.method, ASKER_AGENT[asker], views, kg_ms),
                    cfg,
                )
                total = ((time.perf_counter() - t0) * 1e3, (time.thread_time() - c0) * 1e3)
                for acc, i in ((times[kind], 0), (cpu[kind], 1)):
                    acc["kg_ms"].append(kg_ms[i])
                    acc["heads_ms"].append(total[i] - kg_ms[i])
                kg_ms = [0.0, 0.0]
            times[kind]["scene_ms"].append((time.perf_counter() - t_scene) * 1e3)
            cpu[kind]["scene_ms"].append((time.thread_time() - c_scene) * 1e3)
    out = {
        "command": "python bench/heads_latency.py "
        + " ".join(sys.argv[1:] if argv is None else argv),
        "frames": len(keys),
        "loadavg_before": load_before,
        "loadavg_after": os.getloadavg(),
        "per_asker_median_ms (kg: parse + KG views; heads: the nine answers)": {
            k: {m: round(statistics.median(v), 3) for m, v in t.items() if m != "scene_ms"}
            for k, t in times.items()
        },
        "per_scene_all_nine_nodes_both_askers_ms": {
            k: {
                "median": round(statistics.median(t["scene_ms"]), 3),
                "p90": round(_p90(t["scene_ms"]), 3),
            }
            for k, t in times.items()
        },
        "thread_cpu_median_ms (per asker: kg, heads; per scene)": {
            k: {m: round(statistics.median(v), 3) for m, v in t.items()} for k, t in cpu.items()
        },
        # part of kg_ms (the first asker's) and of scene_ms: parse_scene of the scene JSON
        "parse_scene_median_ms (per scene; wall, thread cpu)": [
            round(statistics.median(v), 3) for v in parse_ms
        ],
    }
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
