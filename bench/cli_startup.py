"""Wall times of the ``gmark`` command as people run it, and the batch build rate, in one run.

    python bench/cli_startup.py [--runs 7] [--batch-scenes 640] [--workers 0 2] [--seed 0]
                                [--kit-frames 160] [--baseline /path/to/other/checkout]

What it does, all in a temporary folder: ``gmark sim`` makes a small simulated kit (2 scenes
x ``--kit-frames`` frames, 2 CAVs) and ``gmark sim frame`` turns a frame into the
V2V4Real-sized scene that ``gmark answer --task all`` answers; every frame of the kit becomes
a scene of the batch (JSON Lines, repeated under new ids up to ``--batch-scenes``), built into
a new on-disk store with ``gmark build batch.jsonl --store DIR --workers N``; a 6-CAV,
728-detection scene is built and validated (``--validate --level core``, engine auto).

Each command runs ``--runs`` times in a fresh interpreter, the commands interleaved (so a load
change hits them alike; with ``--baseline``, that checkout's run of each command right after
ours, both as ``python -c 'from gmark_rdf.cli.main import main; main()'``, which is what the
``gmark`` script does). Prints medians and minima (seconds), the targets of issue 11 and the
load average before and after, as JSON. The machine is shared: read the load average.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
GMARK = "import sys; from gmark_rdf.cli.main import main; sys.exit(main())"
TARGETS_S = {"help": 0.3, "schema": 0.3, "answer": 0.6, "validate_6cav_core": 2.0}


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def gmark(root: Path, *args: str) -> tuple[float, str, float]:
    """Run ``gmark args`` with the package of ``root``: (wall seconds, stdout, CPU seconds of
    the process and its worker processes)."""
    env = os.environ | {"PYTHONPATH": str(root)}
    cpu0, t0 = _children_cpu_s(), time.perf_counter()
    # from the file system root: `python -c` puts the working folder first on sys.path
    out = subprocess.run([sys.executable, "-c", GMARK, *args], env=env, capture_output=True,
                         text=True, timeout=900, cwd="/")
    wall, cpu = time.perf_counter() - t0, _children_cpu_s() - cpu0
    if out.returncode != 0:
        raise SystemExit(f"gmark {' '.join(args)} failed ({out.returncode}): {out.stderr[-2000:]}")
    return wall, out.stdout, cpu


def make_inputs(tmp: Path, seed: int, batch_scenes: int, kit_frames: int) -> dict[str, Any]:
    """The kit, the answer scene, the batch JSON Lines and the 6-CAV scene; their sizes."""
    from gmark_rdf.perception.detection import get_profile
    from gmark_rdf.scene.random import random_scene
    from gmark_rdf.sim.kit import iter_kit_records
    from gmark_rdf.sim.to_scene import frame_to_scene

    gmark(ROOT, "sim", "--scenes", "2", "--frames", str(kit_frames), "--seed", str(seed),
          "--agents", "2",
          "--val-fraction", "0", "--workers", "1", "--out", str(tmp / "kit"))
    kit = tmp / "kit" / "train.jsonl.gz"
    gmark(ROOT, "sim", "frame", str(kit), "--scene", "0", "--frame", str(kit_frames // 3),
          "--seed", str(seed),
          "-o", str(tmp / "scene.json"))
    by_scene: dict[int, list[dict[str, Any]]] = {}
    for r in iter_kit_records(kit):
        by_scene.setdefault(r["scene_index"], []).append(r)
    profile = get_profile("realistic")
    frames = [frame_to_scene(recs, t, profile=profile, seed=seed)
              for recs in by_scene.values() for t in range(len(recs))]
    with open(tmp / "batch.jsonl", "w", encoding="utf-8") as fh:
        for k in range(batch_scenes):
            scene = frames[k % len(frames)]
            fh.write(json.dumps({**scene, "scene_id": f"{scene['scene_id']}-{k}"}) + "\n")
    six = random_scene(seed, 6, 170, p_detect=0.72, span_m=(-100.0, 200.0))
    (tmp / "six.json").write_text(json.dumps(six), encoding="utf-8")

    def detections(s: dict[str, Any]) -> int:
        return sum(len(a["observations"]) for a in s["agents"])

    answer_scene = json.loads((tmp / "scene.json").read_text(encoding="utf-8"))
    return {"answer_scene": {"agents": len(answer_scene["agents"]),
                             "detections": detections(answer_scene)},
            "batch": {"scenes": batch_scenes, "distinct_frames": len(frames),
                      "median_detections": statistics.median(detections(s) for s in frames)},
            "six_cav": {"agents": 6, "detections": detections(six)}}


def time_commands(tmp: Path, runs: int, baseline: Path | None) -> dict[str, Any]:
    commands = {
        "python_startup": None,
        "help": ("--help",),
        "schema": ("schema",),
        "answer": ("answer", str(tmp / "scene.json"), "--task", "all"),
        "validate_6cav_core": ("build", str(tmp / "six.json"), "--validate", "--level", "core"),
    }
    roots = {"this": ROOT} | ({"baseline": baseline} if baseline else {})
    walls: dict[str, dict[str, list[float]]] = {r: {c: [] for c in commands} for r in roots}
    engine = {}
    for _ in range(runs):
        for name, args in commands.items():
            for label, root in roots.items():
                if args is None:
                    t0 = time.perf_counter()
                    subprocess.run([sys.executable, "-c", "pass"], check=True)
                    walls[label][name].append(time.perf_counter() - t0)
                    continue
                wall, out, _ = gmark(root, *args)
                walls[label][name].append(wall)
                if name == "validate_6cav_core":
                    engine[label] = json.loads(out)["validation"].get("engine", "pyshacl")
    result: dict[str, Any] = {}
    for label, per in walls.items():
        result[label] = {name: {"median_s": round(statistics.median(v), 3),
                                "min_s": round(min(v), 3)} for name, v in per.items()}
        result[label]["validate_6cav_core"]["engine"] = engine[label]
    return result


def time_batch(tmp: Path, runs: int, workers: list[int]) -> dict[str, Any]:
    rows: dict[str, list[dict[str, float]]] = {str(w): [] for w in workers}
    for r in range(runs):
        for w in workers:
            store = tmp / f"db-{w}-{r}"
            wall, out, cpu = gmark(ROOT, "build", str(tmp / "batch.jsonl"), "--store",
                                   str(store), "--workers", str(w))
            summary = json.loads(out)
            assert summary["failed"] == 0 and summary["stored"] == summary["scenes"], summary
            rows[str(w)].append({"scenes_per_s": summary["scenes_per_s"],
                                 "with_startup_per_s": summary["scenes"] / wall,
                                 "cpu_ms_per_scene": cpu / summary["scenes"] * 1e3,
                                 "triples_per_scene": summary["triples"] / summary["scenes"]})
            shutil.rmtree(store)
    return {w: {"median_scenes_per_s": round(statistics.median(x["scenes_per_s"] for x in v), 1),
                "best_scenes_per_s": round(max(x["scenes_per_s"] for x in v), 1),
                "median_with_startup_per_s": round(
                    statistics.median(x["with_startup_per_s"] for x in v), 1),
                "median_cpu_ms_per_scene_with_startup": round(
                    statistics.median(x["cpu_ms_per_scene"] for x in v), 2),
                "triples_per_scene": round(v[0]["triples_per_scene"])}
            for w, v in rows.items()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7, help="runs of each command (median)")
    ap.add_argument("--batch-runs", type=int, default=3, help="runs of each batch build")
    ap.add_argument("--batch-scenes", type=int, default=640)
    ap.add_argument("--workers", type=int, nargs="+", default=[0, 2])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--kit-frames", type=int, default=160, help="frames per simulated scene")
    ap.add_argument("--baseline", type=Path, help="another checkout to time alongside (A/B)")
    args = ap.parse_args(argv)
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="gmark-cli-bench-") as name:
        tmp = Path(name)
        inputs = make_inputs(tmp, args.seed, args.batch_scenes, args.kit_frames)
        commands = time_commands(tmp, args.runs, args.baseline)
        batch = time_batch(tmp, args.batch_runs, args.workers)
    print(json.dumps({"cpus": os.cpu_count(), "loadavg_before": load_before,
                      "loadavg_after": os.getloadavg(), "runs": args.runs, "inputs": inputs,
                      "targets_s": TARGETS_S | {"batch_scenes_per_s_at_least": 200},
                      "commands": commands, "batch_build_by_workers": batch}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
