"""``gmark train``: fit the learned heads (Q1–Q9) and write their model files.

    gmark train [--out DIR]                       the default recipe from seeds: simulate, make,
                                                  train every method and semantics
    gmark train --bench DIR [DIR ...] [--method M ...] [--semantics S ...] [--seed N]

Without ``--bench`` the shipped models' recipe (``gmark_rdf.bench.train.TrainingRecipe``) is run
from its seeds, so ``gmark train --out gmark_rdf/heads/learned/models`` rebuilds the shipped files
byte for byte (same library versions). ``--bench`` trains on folders made by ``gmark bench make``
instead; their scenes are split by ``--val-every`` into fitting and threshold selection.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

COMMANDS = {"train": "fit the learned heads and write their model files"}
METHOD_NAMES = ("gmark", "ego-only", "late-fusion", "flat")
SEMANTICS_NAMES = ("official", "corrected")


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("train", help=COMMANDS["train"], description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--bench", nargs="+", type=Path,
                   help="bench folders (gmark bench make); default: the recipe's, simulated")
    p.add_argument("--method", nargs="+", choices=METHOD_NAMES, default=list(METHOD_NAMES))
    p.add_argument("--semantics", nargs="+", choices=SEMANTICS_NAMES,
                   default=list(SEMANTICS_NAMES))
    p.add_argument("--seed", type=int, help="seed of the models (default: the recipe's)")
    p.add_argument("--val-every", type=int, default=None,
                   help="scenes with index %% K == K-1 choose thresholds (default: the recipe's)")
    p.add_argument("--frame-stride", type=int, default=None,
                   help="train on every N-th frame (default: the recipe's)")
    p.add_argument("--workers", type=int, default=None,
                   help="processes building the feature rows (default: one per CPU); the "
                   "models are the same bytes whatever the count")
    p.add_argument("--out", type=Path, default=Path("models"),
                   help="folder for <method>-<semantics>.json (default ./models)")
    p.add_argument("--work", type=Path,
                   help="keep the recipe's simulated kit and bench here (default: a temp folder)")
    p.set_defaults(handler=cmd_train)


def cmd_train(args: argparse.Namespace) -> int:
    from gmark_rdf.bench.train import TrainingRecipe, prepare_recipe_benches, train_methods
    from gmark_rdf.errors import InputError

    recipe = TrainingRecipe()
    seed = recipe.seed if args.seed is None else args.seed
    val_every = recipe.val_every if args.val_every is None else args.val_every
    if val_every < 2:
        raise InputError("--val-every must be >= 2 (one scene in K chooses the thresholds)")
    stride = recipe.frame_stride if args.frame_stride is None else args.frame_stride
    workers = (os.cpu_count() or 1) if args.workers is None else args.workers
    if workers < 1:
        raise InputError("--workers must be >= 1")
    if stride < 1:
        raise InputError("--frame-stride must be >= 1")
    started = time.perf_counter()

    def report(message: str) -> None:
        print(f"{message} ({time.perf_counter() - started:.0f} s)", file=sys.stderr)

    with tempfile.TemporaryDirectory(prefix="gmark-train-") as tmp:
        if args.bench:
            benches = list(args.bench)
            training = {
                "benches": [str(b) for b in benches],
                "seed": seed,
                "val_every": val_every,
                "frame_stride": stride,
            }
            data_s = 0.0
        else:
            work = args.work or Path(tmp)
            print(f"simulating the recipe's data into {work} …", file=sys.stderr)
            benches = prepare_recipe_benches(recipe, work)
            training = {
                "recipe": {
                    **recipe.to_dict(), "seed": seed, "val_every": val_every,
                    "frame_stride": stride,
                }
            }
            data_s = time.perf_counter() - started
        fit_start = time.perf_counter()
        files = train_methods(
            benches,
            methods=args.method,
            semantics=args.semantics,
            seed=seed,
            val_every=val_every,
            frame_stride=stride,
            out_dir=args.out,
            training=training,
            progress=report,
            workers=workers,
        )
    print(
        json.dumps(
            {
                "written": [str(f) for f in files],
                "data_s": round(data_s, 1),
                "training_s": round(time.perf_counter() - fit_start, 1),
            },
            indent=2,
        )
    )
    return 0
