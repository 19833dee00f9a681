"""Time to answer all nine nodes (NQ1–NQ9) of one scene with the learned heads, in one run.

    python bench/heads_latency.py --bench DIR [--models DIR] [--method gmark] [--frames 100]
    python bench/heads_latency.py --bench DIR --compare-with REV [--rounds 5] [--models DIR]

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

``--compare-with REV`` measures the working tree against git revision REV (``git archive`` into
a temporary directory, answering with ``--rev-models`` or REV's shipped models; the working
tree with ``--models`` or its own): two worker processes, pinned to the same CPU, answer each
(frame, heads) in turn, which one goes first alternating, after one warm-up pass; each times
its own thread CPU. Prints per heads kind the median over scenes of the median of the rounds —
a scene (parse, views, the nine answers of both askers), its nine answers of both askers, its
parse — and their ratio: on a shared machine the ratio is what to trust. REV must have
``build_method_view(parsed=...)``.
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

from gmark_rdf.bench.baselines import build_method_view
from gmark_rdf.bench.records import load_questions
from gmark_rdf.bench.run import ASKER_AGENT, bench_config, load_manifest
from gmark_rdf.heads import control
from gmark_rdf.heads.chain import HeadsConfig, answer_chain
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


Groups = dict[tuple[int, int], dict[str, dict[int, str]]]


def _load_bench(bench: Path, frames: int) -> tuple[list[dict[str, object]], list[Groups]]:
    """The first ``frames`` frames' scene JSON and {asker: {node: question}}."""
    manifest = load_manifest(bench)
    files = {
        (s["scenario_index"], s["local_timestamp_index"]): s["file"] for s in manifest["scenes"]
    }
    groups: Groups = {}
    for r in load_questions(bench / manifest["questions"]):
        groups.setdefault((r.scenario_index, r.local_timestamp_index), {}).setdefault(
            r.asker_cav_id, {}
        )[r.node] = r.question
    keys = sorted(groups)[:frames]
    raws = [json.loads((bench / files[k]).read_text(encoding="utf-8")) for k in keys]
    return raws, [{k: groups[k]} for k in keys]


def _configs(models: Path | None, method: str) -> dict[str, HeadsConfig]:
    path = (models or default_model_path(method, "official").parent) / f"{method}-official.json"
    return {
        "rules": bench_config(),
        "learned": bench_config(heads="learned", models=load_models(path)),
    }


def _time_scene(
    raw: dict[str, object], questions: dict[str, dict[int, str]], cfg: HeadsConfig, method: str
) -> dict[str, list[float]]:
    """One scene's times, [wall, thread CPU] ms each: ``parse``, ``scene`` (parse, views, every
    asker's nine answers), per asker ``kg`` (views; the first asker's with the parse) and
    ``heads`` (the answers without the views), askers in order."""
    t_scene, c_scene = time.perf_counter(), time.thread_time()
    parsed = parse_scene(raw)
    parse_ms = [(time.perf_counter() - t_scene) * 1e3, (time.thread_time() - c_scene) * 1e3]
    out: dict[str, list[float]] = {"parse": parse_ms, "kg": [], "heads": []}
    for n, (asker, qs) in enumerate(sorted(questions.items())):
        views: dict[tuple[object, ...], MethodView] = {}
        views_ms = [0.0, 0.0]  # the views built inside the chain (timed apart by view_for)
        t0, c0 = time.perf_counter(), time.thread_time()
        answer_chain(qs, _viewer(raw, parsed, method, ASKER_AGENT[asker], views, views_ms), cfg)
        total = ((time.perf_counter() - t0) * 1e3, (time.thread_time() - c0) * 1e3)
        # parsing counts as evidence (of the first asker's views)
        out["kg"] += [v + (p if n == 0 else 0.0) for v, p in zip(views_ms, parse_ms, strict=True)]
        out["heads"] += [total[0] - views_ms[0], total[1] - views_ms[1]]
    out["scene"] = [(time.perf_counter() - t_scene) * 1e3, (time.thread_time() - c_scene) * 1e3]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bench", required=True, type=Path)
    ap.add_argument("--models", type=Path, help="model folder (default: the shipped models)")
    ap.add_argument("--method", default="gmark")
    ap.add_argument("--frames", type=int, default=100, help="frames to time (default 100)")
    ap.add_argument("--compare-with", metavar="REV", help="A/B against git revision REV")
    ap.add_argument("--rounds", type=int, default=5, help="rounds per side of --compare-with")
    ap.add_argument("--rev-models", type=Path, help="REV's model folder (default: REV's shipped)")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        return _worker(args)
    if args.compare_with:
        return _compare_with(args)
    raws, groups = _load_bench(args.bench, args.frames)
    configs = _configs(args.models, args.method)
    load_before = os.getloadavg()
    names = ("kg_ms", "heads_ms", "scene_ms")
    times: dict[str, dict[str, list[float]]] = {k: {m: [] for m in names} for k in configs}
    cpu: dict[str, dict[str, list[float]]] = {k: {m: [] for m in names} for k in configs}
    parse_ms: list[list[float]] = [[], []]  # wall, thread CPU: parse_scene alone, per scene
    for raw, group in zip(raws, groups, strict=True):
        (questions,) = group.values()
        for kind, cfg in configs.items():  # in turn, so load affects both alike
            t = _time_scene(raw, questions, cfg, args.method)
            for i, acc in enumerate((times[kind], cpu[kind])):
                acc["kg_ms"] += t["kg"][i::2]
                acc["heads_ms"] += t["heads"][i::2]
                acc["scene_ms"].append(t["scene"][i])
                parse_ms[i].append(t["parse"][i])
    out = {
        "command": "python bench/heads_latency.py "
        + " ".join(sys.argv[1:] if argv is None else argv),
        "frames": len(raws),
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


# ------------------------------------------------------------ --compare-with: A/B in turns

_PIN_CPU_ENV = "GMARK_BENCH_PIN_CPU"
PARTS = ("scene", "heads", "parse")


def _worker(args: argparse.Namespace) -> int:
    """Per line ``FRAME KIND`` on stdin, that scene answered once; prints {part: CPU ms}."""
    cpu = os.environ.get(_PIN_CPU_ENV)
    if cpu is not None:
        os.sched_setaffinity(0, {int(cpu)})
    raws, groups = _load_bench(args.bench, args.frames)
    configs = _configs(args.models, args.method)
    print(json.dumps({"frames": len(raws)}), flush=True)
    for line in sys.stdin:
        i, kind = line.split()
        (questions,) = groups[int(i)].values()
        t = _time_scene(raws[int(i)], questions, configs[kind], args.method)
        cpu_ms = {"scene": t["scene"][1], "heads": sum(t["heads"][1::2]), "parse": t["parse"][1]}
        print(json.dumps(cpu_ms), flush=True)
    return 0


def _compare_with(args: argparse.Namespace) -> int:
    root = Path(__file__).resolve().parents[1]
    common = ["--bench", str(args.bench.resolve()), "--frames", str(args.frames)]
    common += ["--method", args.method]
    # both workers on one CPU: they take turns on it, so neither lands on a busier one
    can_pin = hasattr(os, "sched_setaffinity")
    pin = {_PIN_CPU_ENV: str(max(os.sched_getaffinity(0)))} if can_pin else {}
    with tempfile.TemporaryDirectory() as tmp:
        archive = subprocess.run(
            ["git", "-C", str(root), "archive", args.compare_with], check=True, capture_output=True
        ).stdout
        subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
        def models(path: Path | None) -> list[str]:
            return [] if path is None else ["--models", str(path.resolve())]

        sides = {
            args.compare_with: (tmp, models(args.rev_models)),
            "working tree": (str(root), models(args.models)),
        }
        workers = {
            name: subprocess.Popen(
                [sys.executable, str(Path(__file__).resolve()), "--worker", *common, *extra],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, cwd=path,
                env={**os.environ, "PYTHONPATH": path, **pin},
            )
            for name, (path, extra) in sides.items()
        }
        counts = {json.loads(_ask(w, None))["frames"] for w in workers.values()}
        if len(counts) != 1:
            raise SystemExit(f"the workers read different numbers of frames: {sorted(counts)}")
        frames = counts.pop()
        # times[side][kind][part][frame]: one value per round (the first pass warms up)
        times: dict[str, dict[str, dict[str, list[list[float]]]]] = {
            n: {k: {p: [[] for _ in range(frames)] for p in PARTS} for k in _KINDS}
            for n in workers
        }
        turn = 0
        for r in range(args.rounds + 1):
            for i in range(frames):
                for kind in _KINDS:
                    turn += 1
                    for name in list(workers)[:: 1 if turn % 2 else -1]:
                        got = json.loads(_ask(workers[name], f"{i} {kind}"))
                        for part in PARTS:
                            if r:
                                times[name][kind][part][i].append(got[part])
        for w in workers.values():
            assert w.stdin is not None
            w.stdin.close()
            w.wait()
    load = os.getloadavg()
    print(f"thread CPU ms (median over {frames} scenes of the median of {args.rounds} rounds; "
          f"the workers take turns every scene{', on one CPU' if pin else ''}); load average "
          f"{load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    old, new = times[args.compare_with], times["working tree"]
    for kind in _KINDS:
        for part in PARTS:
            mo, mn = (statistics.median(map(statistics.median, side[kind][part]))
                      for side in (old, new))
            print(f"  {kind:7s} {part:6s} {args.compare_with}: {mo:7.2f}  working tree: "
                  f"{mn:7.2f}  ratio {mn / mo:.3f}")
    return 0


_KINDS = ("rules", "learned")


def _ask(w: subprocess.Popen[str], line: str | None) -> str:
    assert w.stdin is not None and w.stdout is not None
    if line is not None:
        w.stdin.write(line + "\n")
        w.stdin.flush()
    reply = w.stdout.readline()
    if not reply:
        raise SystemExit(f"a worker stopped (exit code {w.wait()}); run it alone to see why")
    return reply


if __name__ == "__main__":
    sys.exit(main())
