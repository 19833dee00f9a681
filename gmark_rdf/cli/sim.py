"""``gmark sim`` (kit generation, stats, frame -> scene JSON, plot) and ``gmark synth``."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

from gmark_rdf.errors import InputError, Problem

# heavy modules (numpy, the simulator) are imported inside the functions that use them: see
# gmark_rdf.cli.main on start-up
COMMANDS = {
    "sim": "cooperative traffic simulator and kits",
    "synth": "one seeded simulated cooperative scene JSON",
}


def _is_real(kit: str, real_dir: Path) -> bool:
    return kit == "real" or Path(kit).resolve() in (
        real_dir.resolve(),
        (real_dir / "train.jsonl.gz").resolve(),
    )


def _records(kit: str, real_dir: Path) -> Any:
    from gmark_rdf.scene.adapters.real_kit import iter_real_frames
    from gmark_rdf.sim.kit import iter_kit_records

    if _is_real(kit, real_dir):
        return iter_real_frames(real_dir)
    path = Path(kit)
    if not path.exists():
        raise InputError(f"kit {kit!r} not found; give a directory, a .jsonl.gz or 'real'")
    return iter_kit_records(path)


def _write(text: str, out: str | None) -> None:
    if out:
        Path(out).write_text(text)
    else:
        sys.stdout.write(text)


def _real_dir(args: argparse.Namespace) -> Path:
    from gmark_rdf.scene.adapters.real_kit import default_real_dir

    return Path(args.real_dir) if args.real_dir else default_real_dir()


def run_generate(args: argparse.Namespace) -> int:
    from gmark_rdf.sim.kit import generate_kit

    if not args.out:
        raise InputError("gmark sim needs --out DIR (or a subcommand: stats, frame, plot)")
    from tqdm import tqdm

    start = time.perf_counter()
    with tqdm(total=args.scenes, desc="scenes", unit="scene", file=sys.stderr, disable=None) as bar:
        manifest = generate_kit(
            out_dir=Path(args.out),
            n_scenes=args.scenes,
            n_frames=args.frames,
            seed=args.seed,
            n_cavs=args.agents,
            val_fraction=args.val_fraction,
            workers=args.workers,
            profile=args.profile,
            progress=bar,
        )
    summary = {
        "out": args.out,
        "seconds": round(time.perf_counter() - start, 2),
        "files": manifest["files"],
    }
    if "val" not in manifest["files"]:
        print(f"note: --val-fraction {args.val_fraction:g} of {args.scenes} scene(s) leaves no "
              "scene for a val split: only train was written", file=sys.stderr)
    print(json.dumps(summary, indent=2))
    return 0


def run_stats(args: argparse.Namespace) -> int:
    from gmark_rdf.sim.stats import compute_kit_stats, format_stats_table

    real_dir = _real_dir(args)
    columns = []
    for kit in args.kits:
        name = "real" if _is_real(kit, real_dir) else Path(kit).name
        columns.append((name, compute_kit_stats(_records(kit, real_dir))))
    if args.json:
        print(
            json.dumps(
                {name: st.as_dict() | {"frames": st.frames} for name, st in columns}, indent=2
            )
        )
    else:
        print(format_stats_table(columns, tolerance=args.tolerance))
    return 0


def _scene_records(args: argparse.Namespace) -> tuple[list[dict[str, Any]], bool]:
    from gmark_rdf.scene.adapters.real_kit import iter_real_frames
    from gmark_rdf.sim.kit import load_kit_scene

    real_dir = _real_dir(args)
    if _is_real(args.kit, real_dir):
        recs = [r for r in iter_real_frames(real_dir) if r["scene_index"] == args.scene]
        if not recs:
            raise InputError(f"scene {args.scene} is not in the real kit")
        return recs, True
    return load_kit_scene(Path(args.kit), args.scene, args.split), False


def _frame_index(records: list[dict[str, Any]], frame: int) -> int:
    for i, r in enumerate(records):
        if r["frame"] == frame:
            return i
    raise InputError(f"frame {frame} not in scene (frames 0..{len(records) - 1})")


def run_frame(args: argparse.Namespace) -> int:
    from gmark_rdf.perception.detection import get_profile
    from gmark_rdf.scene.adapters.real_kit import real_frame_to_scene
    from gmark_rdf.sim.to_scene import frame_to_scene, has_poses

    records, real = _scene_records(args)
    t = _frame_index(records, args.frame)
    profile = get_profile(args.profile)
    estimated = not real and not has_poses(records[t])
    if real or estimated:
        scene = real_frame_to_scene(
            records[t],
            profile=profile,
            seed=args.seed,
            coordinates=args.coordinates,
            history=args.history,
        )
    else:
        scene = frame_to_scene(
            records,
            t,
            profile=profile,
            coordinates=args.coordinates,
            history=args.history,
            seed=args.seed,
        )
    if estimated:
        print(f"frame {args.frame} of scene {args.scene} has no CAV poses: CAV_1's pose is "
              "estimated from the boxes both CAVs annotated, as for the real train split",
              file=sys.stderr)
    _write(json.dumps(scene, indent=1) + "\n", args.output)
    return 0


def run_plot(args: argparse.Namespace) -> int:
    from gmark_rdf.sim.plot import render_frame_png

    records, _ = _scene_records(args)
    render_frame_png(records[_frame_index(records, args.frame)], Path(args.output))
    print(args.output)
    return 0


def unsatisfiable(what: str, exc: ValueError, options: str) -> InputError:
    """The input error for command-line options the simulator cannot satisfy (its
    ``ValueError``, e.g. ``--agents 0`` or more partners than it can place)."""
    return InputError(f"cannot {what}: {exc}", [Problem(
        pointer="/", found=options, expected=f"parameters the simulator can satisfy ({exc})")])


def run_synth(args: argparse.Namespace) -> int:
    from gmark_rdf.sim.synth import synth_scene

    try:
        scene = synth_scene(
            agents=args.agents, seed=args.seed, history=args.history, profile=args.profile
        )
    except ValueError as exc:
        raise unsatisfiable("synthesize this scene", exc,
                            f"--agents {args.agents} --history {args.history}") from exc
    _write(json.dumps(scene, indent=1) + "\n", args.output)
    return 0


def run_ap(args: argparse.Namespace) -> int:
    """AP of a detection profile on a kit's ground-truth frames (V2V4Real's evaluation)."""
    from gmark_rdf.perception.detection import get_profile
    from gmark_rdf.perception.evaluate import evaluate_profile_ap

    report = evaluate_profile_ap(
        _records(args.kit, _real_dir(args)),
        profile=get_profile(args.profile),
        seed=args.seed,
        sort=args.sort,
    )
    doc = {"kit": args.kit, "profile": args.profile, "seed": args.seed, **report.to_dict()}
    text = json.dumps(doc, indent=1) + "\n"
    if args.out:
        Path(args.out).write_text(text)
    print(text, end="")
    return 0


def _kit_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("kit", help="kit directory, .jsonl.gz, or 'real' (the shared V2V4Real GT)")
    p.add_argument("--scene", type=int, required=True, help="scene_index")
    p.add_argument("--frame", type=int, required=True, help="local frame index")
    p.add_argument("--split", default=None, help="split of a kit directory holding several")


def register(subparsers: Any) -> None:
    from gmark_rdf.perception.detection import PROFILES

    real_help = "real kit directory (default $GMARK_V2V4REAL_DIR or ../shared/data/v2v4real_gt)"
    profiles = sorted(PROFILES)
    sim = subparsers.add_parser(
        "sim",
        help=COMMANDS["sim"],
        description="Generate a simulated kit (train/val .jsonl.gz + "
        "manifest), or use a subcommand.",
    )
    sim.add_argument("--scenes", type=int, default=40)
    sim.add_argument("--frames", type=int, default=300)
    sim.add_argument("--seed", type=int, default=0)
    sim.add_argument("--agents", type=int, default=2, help="CAVs per scene (>= 2)")
    sim.add_argument("--out", help="output directory")
    sim.add_argument("--val-fraction", type=float, default=0.2)
    sim.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    sim.add_argument(
        "--profile",
        choices=profiles,
        default="realistic",
        help="recorded in the manifest; kits hold ground truth, profiles apply "
        "when frames become scene JSON",
    )
    sim.add_argument("--real-dir", default=None, help=real_help)
    sim.set_defaults(handler=run_generate)
    sub = sim.add_subparsers(dest="sim_command", metavar="SUBCOMMAND")
    st = sub.add_parser("stats", help="calibration statistics of kits, side by side")
    st.add_argument("kits", nargs="+", help="kits; the first column is the reference")
    st.add_argument("--json", action="store_true")
    st.add_argument("--tolerance", type=float, default=0.2)
    st.add_argument("--real-dir", default=None, help=real_help)
    st.set_defaults(handler=run_stats)
    fr = sub.add_parser("frame", help="convert one kit frame into a scene JSON")
    _kit_args(fr)
    fr.add_argument("--profile", choices=profiles, default="realistic")
    fr.add_argument("--coordinates", choices=("ego", "agent"), default="ego")
    fr.add_argument("--history", type=int, default=0)
    fr.add_argument("--seed", type=int, default=0)
    fr.add_argument("-o", "--output", default=None)
    fr.add_argument("--real-dir", default=None, help=real_help)
    fr.set_defaults(handler=run_frame)
    pl = sub.add_parser("plot", help="bird's-eye PNG of one kit frame")
    _kit_args(pl)
    pl.add_argument("-o", "--output", required=True)
    pl.add_argument("--real-dir", default=None, help=real_help)
    pl.set_defaults(handler=run_plot)
    ap = sub.add_parser(
        "ap",
        help="AP@0.5/0.7 of a detection profile on a kit's ground truth, ego-only and late "
        "fusion, scored as V2V4Real scores its detectors",
    )
    ap.add_argument(
        "--kit", required=True, help="'real' (the shared V2V4Real train GT) or a kit .jsonl.gz/dir"
    )
    ap.add_argument("--profile", choices=profiles, default="realistic")
    ap.add_argument("--seed", type=int, default=0, help="seed of the detection model")
    ap.add_argument(
        "--sort",
        choices=("frame", "global"),
        default="frame",
        help="frame: V2V4Real's AP (matches accumulated in frame order); global: re-sorted "
        "by confidence across frames",
    )
    ap.add_argument("--out", default=None, help="write the JSON report here too")
    ap.add_argument("--real-dir", default=None, help=real_help)
    ap.set_defaults(handler=run_ap)
    sy = subparsers.add_parser("synth", help=COMMANDS["synth"])
    sy.add_argument("--agents", type=int, default=2)
    sy.add_argument("--seed", type=int, default=0)
    sy.add_argument("--history", type=int, default=0)
    sy.add_argument("--profile", choices=profiles, default="realistic")
    sy.add_argument("-o", "--output", default=None)
    sy.set_defaults(handler=run_synth)
