"""Calibration of the simulator's defaults across seeds, against the real V2V4Real train GT.

Usage:  python bench/sim_calibration.py [--seeds 1 2 3] [--scenes 20] [--frames 150]
                                        [--split all|train] [--keep DIR] [--kits DIR ...]

Simulates one kit per seed with the default ``SimConfig`` (or reads ``--kits`` already made),
computes ``gmark sim stats`` figures of each (``--split all``: both splits, the whole kit;
``train``: train only) and prints one Markdown table: the real figure, each seed, their mean,
the mean's relative deviation and the worst seed's. A figure is ``ok`` when the mean is within
``--mean-tolerance`` (10 %) and every seed within ``--each-tolerance`` (20 %): issue 11's target
is every figure ok for three seeds other than 0.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from gmark_rdf.scene.adapters.real_kit import default_real_dir, iter_real_frames
from gmark_rdf.sim.kit import generate_kit, iter_kit_records
from gmark_rdf.sim.stats import compute_kit_stats, format_seeds_table


def _kit_stats(path: Path, split: str):  # type: ignore[no-untyped-def]
    files = [path / "train.jsonl.gz"] if split == "train" else [path]
    return compute_kit_stats(r for f in files for r in iter_kit_records(f))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    p.add_argument("--scenes", type=int, default=20)
    p.add_argument("--frames", type=int, default=150)
    p.add_argument("--split", choices=("all", "train"), default="all")
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    p.add_argument("--keep", type=Path, default=None, help="write the kits to DIR/seed-N")
    p.add_argument("--kits", type=Path, nargs="+", default=None, help="use these kits instead")
    p.add_argument("--mean-tolerance", type=float, default=0.1)
    p.add_argument("--each-tolerance", type=float, default=0.2)
    p.add_argument("--real-dir", type=Path, default=None)
    args = p.parse_args()
    real = compute_kit_stats(iter_real_frames(args.real_dir or default_real_dir()))
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        if args.kits:
            kits = [(path.name, path) for path in args.kits]
        else:
            base = args.keep or Path(tmp)
            kits = []
            for seed in args.seeds:
                out = base / f"seed-{seed}"
                generate_kit(
                    out_dir=out,
                    n_scenes=args.scenes,
                    n_frames=args.frames,
                    seed=seed,
                    workers=args.workers,
                )
                kits.append((f"seed {seed}", out))
        stats = [(name, _kit_stats(path, args.split)) for name, path in kits]
    print(
        format_seeds_table(
            real,
            stats,
            mean_tolerance=args.mean_tolerance,
            each_tolerance=args.each_tolerance,
        )
    )
    how = "read" if args.kits else f"{args.scenes} scenes x {args.frames} frames, simulated"
    print(f"\nkits: {how}; split: {args.split}; {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
