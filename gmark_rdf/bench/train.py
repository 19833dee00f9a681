"""Training the learned heads: fit, choose thresholds on data the models did not see, write files.

    train_methods(bench_dirs, methods=..., semantics=..., ...) -> the model files written
    train_heads(parts, method=..., semantics=..., seed=...) -> HeadModels
    choose_thresholds / choose_override_threshold / choose_hold_threshold

Thresholds follow the official metrics. Q1–Q4: the acceptance model is fitted on every scene
(``train`` and ``val``) and its thresholds are chosen on out-of-fold probabilities (three folds by
scene, ``_out_of_fold``): Q1–Q3 the mean over τ ∈ {0.5, 1, 2, 4} m of the micro F1, Q4 that
and its existence F1 (see ``choose_thresholds``). The other heads are fitted on ``train`` and
their thresholds chosen on ``val`` (scenes never used to fit them): Q5/Q7 action and Q8 accuracy,
Q9 the collision rate, then L2.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from gmark_rdf.bench.constants import DISTANCE_THRESHOLDS_M
from gmark_rdf.bench.metrics import (
    compute_any_match_counts,
    compute_existence,
    compute_greedy_matches,
    compute_prf,
)
from gmark_rdf.bench.train_data import (
    Group,
    MotionData,
    RetrievalData,
    TrajectoryData,
    build_control_data,
    build_motion_data,
    build_notability_data,
    build_retrieval_data,
    build_trajectory_data,
    iter_groups,
    merge_motion,
    merge_retrieval,
    merge_trajectory,
)
from gmark_rdf.bench.train_workers import PartWorkers, run_forked, single_threaded
from gmark_rdf.errors import InputError
from gmark_rdf.heads.learned.control import FEATURES as CONTROL_FEATURES
from gmark_rdf.heads.learned.control import NEVER as CONTROL_NEVER
from gmark_rdf.heads.learned.control import (
    compute_picks,
    fit_control,
    override,
)
from gmark_rdf.heads.learned.forest import TreeEnsemble
from gmark_rdf.heads.learned.model_file import HeadModels, save_models
from gmark_rdf.heads.learned.motion import (
    fit_motion,
    learned_motion_predictor,
)
from gmark_rdf.heads.learned.notability import fit_notability
from gmark_rdf.heads.learned.retrieval import (
    TASKS,
    RetrievalModel,
    fit_retrieval,
)
from gmark_rdf.heads.learned.trajectory import FEATURES as TRAJECTORY_FEATURES
from gmark_rdf.heads.learned.trajectory import (
    NEVER,
    TrajectoryModel,
    collision_probability,
    fit_trajectory,
)
from gmark_rdf.heads.objects import MethodView
from gmark_rdf.qa.geometry import MAX_ANSWER_OBJECTS

Item = tuple[str, np.ndarray, int, list[tuple[float, float]]]
CV_FOLDS = 3
#: F1 within this of the best is as good for NQ5's threshold, which then minimises pair distance
NQ5_F1_SLACK = 0.01


def _out_of_fold(x: np.ndarray, fold: np.ndarray, models: Mapping[int, TreeEnsemble]) -> np.ndarray:
    """Q1–Q4 thresholds are chosen on out-of-fold probabilities: every row scored by the model
    fitted without its fold (scenes split into ``CV_FOLDS`` by scenario index). A held-out split
    of a few scenes chose thresholds that did not carry to other scenes (Q3's F1 over
    thresholds is flat and noisy on ~250 objects); every training scene scored once is what a
    threshold can rely on. Rows of a fold without a model (all rows in one fold) score 0."""
    p = np.zeros(len(x))
    for f, model in models.items():
        test = fold == f
        p[test] = model.predict_proba(x[test])[:, 1]
    return p


def choose_thresholds(
    p: np.ndarray, data: RetrievalData, grid: Sequence[float] = tuple(np.linspace(0.05, 0.95, 19))
) -> dict[str, float]:
    """Per task, the threshold on the acceptance probability that maximises the split's score,
    smoothed over the grid (each point's score averaged with its neighbours': ``_smoothed``;
    ties: the lower threshold): the mean F1 over the official distance thresholds (Q1–Q3:
    greedy one-to-one, d < τ); for Q4, whose official localisation F1 only counts samples where
    both sides assert an object, the mean of that and the existence F1 — localisation alone
    would reward answering "There is no notable object" whenever unsure. NQ5's threshold (at
    least Q4's: NQ5 answers for objects NQ4 accepted) is Q4's probability scored against the NQ5
    references by the one-to-one F1, which a doubtful extra object costs, unlike Q4's any-match
    localisation (``heads.learned.retrieval``); among the thresholds within ``NQ5_F1_SLACK`` of
    the best F1, the one with the lowest mean distance over the official greedy pairs (NQ5's
    ``l2_0s``: the metric pairs an object with a reference however far, so a wrong one costs
    metres where it costs F1 one false object in thousands; ties: the lower threshold).

    An item's answer at a threshold is a prefix of its candidates by descending probability (at
    most 3), so each item's counts are computed once per prefix length (0–3) and every threshold
    of the grid only adds them up."""
    grid = sorted(grid)
    out = {}
    for task in TASKS:
        items = [it for it in data.items if it[0] == task]
        table = _PrefixTable(p, items, any_match=task == "q4")
        score = table.q4_score if task == "q4" else table.grounding_score
        smooth = _smoothed([score(thr) for thr in grid])
        best = max(range(len(grid)), key=lambda i: (round(smooth[i], 12), -grid[i]))
        out[task] = float(grid[best])
    if data.nq5_items:
        table = _PrefixTable(p, data.nq5_items, any_match=False)
        above = [thr for thr in grid if thr >= out["q4"]]
        f1 = {thr: round(table.grounding_score(thr), 12) for thr in above}
        near_best = [thr for thr in above if f1[thr] >= max(f1.values()) - NQ5_F1_SLACK]
        out["q5"] = float(min(near_best, key=lambda thr: (round(table.pair_l2(thr), 12), thr)))
    return out


def _smoothed(scores: Sequence[float]) -> list[float]:
    """Each score averaged with its grid neighbours' (two at the ends). Why: Q4's score varies
    by < 0.002 over thresholds 0.05–0.65 on the recipe's split, so its raw maximum is noise (a
    change upstream of the heads moved it from 0.15 to 0.6 for a gain of 1e-4); a neighbourhood
    mean prefers a threshold whose neighbours score well too."""
    n = len(scores)
    return [float(np.mean(scores[max(0, i - 1) : i + 2])) for i in range(n)]


class _PrefixTable:
    """Per item: its candidates' probabilities sorted descending and, per prefix length k = 0..3
    and official distance threshold τ, the counts the scores need."""

    def __init__(self, p: np.ndarray, items: list[Item], *, any_match: bool) -> None:
        n_tau = len(DISTANCE_THRESHOLDS_M)
        # (items, 3) each item's probabilities, descending, padded with -inf
        self.sorted_p = np.full((len(items), MAX_ANSWER_OBJECTS), -np.inf)
        self.n_gt = np.array([len(ref) for *_, ref in items], dtype=np.int64)
        # (items, 4, τ): one-to-one hits (grounding) or (ok_pred, ok_gt) any-match counts (Q4)
        self.hits = np.zeros((len(items), MAX_ANSWER_OBJECTS + 1, n_tau), dtype=np.int64)
        self.ok_gt = np.zeros_like(self.hits)
        self.pair_m = np.zeros((len(items), MAX_ANSWER_OBJECTS + 1))  # Σ greedy pair distances
        self.n_pairs = np.zeros((len(items), MAX_ANSWER_OBJECTS + 1), dtype=np.int64)
        for n, (_, points, start, ref) in enumerate(items):
            pk = p[start : start + len(points)]
            order = np.argsort(-pk, kind="stable")[:MAX_ANSWER_OBJECTS]
            self.sorted_p[n, : len(order)] = pk[order]
            gt = np.asarray(ref, dtype=np.float64).reshape(-1, 2)
            for k in range(1, len(order) + 1):
                pred = points[order[:k]]
                if any_match:
                    for t, tau in enumerate(DISTANCE_THRESHOLDS_M):
                        self.hits[n, k, t], self.ok_gt[n, k, t] = compute_any_match_counts(
                            pred, gt, tau
                        )
                else:
                    d = np.array([d for _, _, d in compute_greedy_matches(pred, gt)])
                    self.hits[n, k] = [int(np.sum(d < tau)) for tau in DISTANCE_THRESHOLDS_M]
                    self.pair_m[n, k], self.n_pairs[n, k] = float(d.sum()), len(d)

    def picks(self, thr: float) -> np.ndarray:
        """(items,) how many candidates each item answers at ``thr``."""
        k: np.ndarray = np.count_nonzero(self.sorted_p >= thr, axis=1)
        return k

    def grounding_score(self, thr: float) -> float:
        k = self.picks(thr)
        hits = self.hits[np.arange(len(k)), k].sum(axis=0)
        n_pred, n_gt = int(k.sum()), int(self.n_gt.sum())
        return float(
            np.mean([compute_prf(int(h), n_pred, int(h), n_gt).f1 for h in hits])
        )

    def pair_l2(self, thr: float) -> float:
        """Mean distance over the greedy pairs (0 without pairs)."""
        k = self.picks(thr)
        rows = np.arange(len(k))
        n = int(self.n_pairs[rows, k].sum())
        return float(self.pair_m[rows, k].sum()) / n if n else 0.0

    def q4_score(self, thr: float) -> float:
        k = self.picks(thr)
        exist = compute_existence(self.n_gt > 0, k > 0)
        both = (k > 0) & (self.n_gt > 0)
        rows = np.flatnonzero(both)
        ok_p = self.hits[rows, k[rows]].sum(axis=0)
        ok_g = self.ok_gt[rows, k[rows]].sum(axis=0)
        n_p, n_g = int(k[rows].sum()), int(self.n_gt[rows].sum())
        f1 = [
            compute_prf(int(a), n_p, int(b), n_g).f1 if both.any() else 0.0
            for a, b in zip(ok_p, ok_g, strict=True)
        ]
        return (float(np.mean(f1)) + exist.f1) / 2


def choose_override_threshold(
    ens: TreeEnsemble, x: np.ndarray, rule: np.ndarray, truth: np.ndarray
) -> float:
    """The confidence above which a control classifier overrides the rule, maximising the
    split's accuracy (ties: the higher threshold, closer to the rule)."""
    pick, conf = compute_picks(ens, x)
    grid = (*np.linspace(0.5, 0.95, 10), CONTROL_NEVER)
    return float(
        max(
            grid,
            key=lambda t: (round(float(np.mean(override(rule, pick, conf, t) == truth)), 12), t),
        )
    )


def choose_hold_threshold(p: np.ndarray, data: TrajectoryData) -> float:
    """The threshold on P(collision) minimising the split's collision rate, then its L2 (a
    held-back plan costs L2 against the reference, the plan itself none)."""
    grid = (*np.linspace(0.05, 0.95, 19), NEVER)
    held = data.x[:, TRAJECTORY_FEATURES.index("held_back")] > 0

    def cost(thr: float) -> tuple[float, float, float]:
        hold = held & (p >= thr)
        cr = float(np.mean(np.where(hold, data.held_collides, data.plan_collides))) if len(p) else 0
        l2 = float(np.mean(np.where(hold, data.held_l2_m, 0.0))) if len(p) else 0.0
        return (round(cr, 12), round(l2, 12), -thr)

    return float(min(grid, key=cost))


def _require_rows(counts: Mapping[str, tuple[int, int | None]]) -> None:
    """InputError naming every head without rows to fit (or, where it has its own — ``None``:
    it has none —, to choose its thresholds on): the benches lack that node's questions (or
    their reference fields)."""
    missing = [
        f"{head}: {n_fit} rows to fit, {n_held or 0} to choose thresholds"
        for head, (n_fit, n_held) in counts.items()
        if not n_fit or n_held == 0
    ]
    if missing:
        raise InputError(
            "the benches give a head no training rows — "
            + "; ".join(missing)
            + " (the node's questions, with their reference fields, must be in both the fitting "
            "and the threshold scenes: make the benches with `gmark bench make`, or lower "
            "--val-every)"
        )


def _medians(x: np.ndarray) -> tuple[float, ...]:
    """Each column's median over the training rows (``_require_rows``: there are some)."""
    return tuple(float(v) for v in np.median(x, axis=0))


def _phase1(
    fit: list[Group], held: list[Group], method: str, semantics: str
) -> tuple[RetrievalData, RetrievalData, MotionData, MotionData, Any, Any]:
    return (
        build_retrieval_data(fit, method, semantics),
        build_retrieval_data(held, method, semantics),
        build_motion_data(fit, method),
        build_motion_data(held, method),
        (build_notability_data(fit, method, semantics), build_control_data(fit, method)),
        build_control_data(held, method),
    )


def _phase2(
    fit: list[Group], held: list[Group], method: str, motion_model: Any
) -> tuple[TrajectoryData, TrajectoryData]:
    def predictor_of(view: MethodView) -> Any:
        return learned_motion_predictor(motion_model, view.kg)

    return (
        build_trajectory_data(fit, method, predictor_of),
        build_trajectory_data(held, method, predictor_of),
    )


def train_heads(
    parts: PartWorkers,
    *,
    method: str,
    semantics: str,
    seed: int,
    training: Mapping[str, Any] | None = None,
    workers: int = 1,
    progress: Callable[[str], None] | None = None,
) -> HeadModels:
    """Fit every learned head of ``method`` on the parts' fitting groups; thresholds on their
    held-out groups. The feature rows are built by the parts' workers (the same rows, in the same
    order, as one serial pass) and the independent fits run in ``workers`` processes; each model
    is fitted with one thread (scikit-learn's OpenMP threads spin-wait: on a shared 2-core
    machine two threads fit a 12,500-row model in 20 s, one in 2.7 s — and one thread gives the
    same bytes on any machine)."""
    with single_threaded():
        return _train_heads(
            parts, method=method, semantics=semantics, seed=seed, training=training,
            workers=workers, say=progress or (lambda _: None),
        )


def _train_heads(
    parts: PartWorkers,
    *,
    method: str,
    semantics: str,
    seed: int,
    training: Mapping[str, Any] | None,
    workers: int,
    say: Callable[[str], None],
) -> HeadModels:
    p1 = parts.map(_phase1, method, semantics)
    say(f"{method}-{semantics}: feature rows built")
    ret, ret_val = merge_retrieval([p[0] for p in p1]), merge_retrieval([p[1] for p in p1])
    mot, mot_val = merge_motion([p[2] for p in p1]), merge_motion([p[3] for p in p1])
    nx = np.vstack([p[4][0][0] for p in p1])
    ny = np.concatenate([p[4][0][1] for p in p1])
    cx = np.vstack([p[4][1][0] for p in p1])
    speed = np.concatenate([p[4][1][1] for p in p1])
    steering = np.concatenate([p[4][1][2] for p in p1])
    vx = np.vstack([p[5][0] for p in p1])
    vspeed = np.concatenate([p[5][1] for p in p1])
    vsteer = np.concatenate([p[5][2] for p in p1])

    ret_all = merge_retrieval([ret, ret_val])
    x, y = ret_all.stacked()
    mx, along, across, action = mot.stacked()
    vmx, _, _, vaction = mot_val.stacked()
    _require_rows(
        {
            "retrieval (NQ1–NQ4)": (len(x), None),
            "motion (NQ5)": (len(mx), len(vmx)),
            "notability (NQ6)": (len(nx), None),
            "control (NQ8)": (len(cx), len(vx)),
        }
    )
    fold = ret_all.row_scenes() % CV_FOLDS
    folds = [f for f in range(CV_FOLDS) if (fold == f).any() and (fold != f).any()]
    fitted = run_forked(
        [
            *(partial(fit_retrieval, x[fold != f], y[fold != f], seed) for f in folds),
            partial(fit_retrieval, x, y, seed),
            partial(fit_motion, mx, along, across, action, seed),
            partial(fit_control, cx, speed, steering, seed),
            partial(fit_notability, nx, ny, seed),
        ],
        workers,
    )
    *fold_models, accept, motion_model, ctl, notability = fitted
    say(f"{method}-{semantics}: {len(fitted)} models fitted")
    oof = _out_of_fold(x, fold, dict(zip(folds, fold_models, strict=True)))
    thresholds = choose_thresholds(oof, ret_all)
    motion_model = replace(
        motion_model,
        action_threshold=choose_override_threshold(
            motion_model.action, vmx, mot_val.rule_actions(), vaction
        ),
    )
    ctl = replace(
        ctl,
        speed_threshold=choose_override_threshold(
            ctl.speed, vx, vx[:, CONTROL_FEATURES.index("held_speed")], vspeed
        ),
        steering_threshold=choose_override_threshold(
            ctl.steering, vx, vx[:, CONTROL_FEATURES.index("held_steering")], vsteer
        ),
    )
    say(f"{method}-{semantics}: thresholds chosen")
    p2 = parts.map(_phase2, method, motion_model)
    say(f"{method}-{semantics}: trajectory rows built")
    tdata, tval = merge_trajectory([p[0] for p in p2]), merge_trajectory([p[1] for p in p2])
    _require_rows({"trajectory (NQ9)": (len(tdata.x), len(tval.x))})
    collision = fit_trajectory(tdata.x, tdata.plan_collides, seed)
    traj = TrajectoryModel(collision=collision)
    hold = choose_hold_threshold(collision_probability(traj, tval.x), tval)
    return HeadModels(
        method=method,
        semantics=semantics,
        medians={
            name: _medians(rows)
            for name, rows in (
                ("retrieval", x),
                ("motion", mx),
                ("notability", nx),
                ("control", cx),
                ("trajectory", tdata.x),
            )
        },
        retrieval=RetrievalModel(ensemble=accept, thresholds=thresholds),
        motion=motion_model,
        notability=notability,
        control=ctl,
        trajectory=TrajectoryModel(collision=collision, threshold=hold),
        training=dict(training or {}),
    )


# --- the default recipe: simulated data from a seed, every method, both semantics -------------


@dataclass(frozen=True, slots=True, kw_only=True)
class TrainingRecipe:
    """How the shipped models are made, from seeds only (``gmark train`` with no ``--bench``).

    A simulated kit (``gmark sim``) of ``sim_scenes`` × ``sim_frames`` frames; its train split
    through ``gmark bench make`` once per detection profile of ``profiles`` (``history`` frames;
    realistic detections, and oracle ones so that the heads also know perfect evidence when they
    see it); scenes with ``scenario_index % val_every == val_every - 1`` choose the thresholds,
    the others fit. The kit's val split is never used: it is the simulated evaluation set.
    """

    sim_scenes: int = 24
    sim_frames: int = 150
    sim_seed: int = 1
    profiles: tuple[str, ...] = ("realistic", "oracle")
    bench_seed: int = 0
    history: int = 5
    val_every: int = 5
    frame_stride: int = 2  # every other frame: 0.1 s apart, consecutive frames nearly repeat
    seed: int = 0

    def to_dict(self) -> dict[str, Any]:
        return {f: getattr(self, f) for f in self.__dataclass_fields__}


def split_groups(
    groups: Sequence[Group], val_every: int, frame_stride: int = 1
) -> tuple[list[Group], list[Group]]:
    """(fit, threshold) groups, split by scene, every ``frame_stride``-th frame."""
    groups = [g for g in groups if g.key[1] % frame_stride == 0]
    val = [g for g in groups if g.key[0] % val_every == val_every - 1]
    fit = [g for g in groups if g.key[0] % val_every != val_every - 1]
    if not fit or not val:
        raise InputError(
            f"need scenes in both splits (scenario_index % {val_every}); the bench has "
            f"{len({g.key[0] for g in groups})} scene(s): make more or lower val_every"
        )
    return fit, val


def prepare_recipe_benches(recipe: TrainingRecipe, work_dir: Path) -> list[Path]:
    """Simulate the recipe's kit and make its train split's bench folder per profile."""
    from gmark_rdf.bench.make import make_benchmark
    from gmark_rdf.sim.kit import generate_kit

    kit = work_dir / "kit"
    generate_kit(
        out_dir=kit, n_scenes=recipe.sim_scenes, n_frames=recipe.sim_frames, seed=recipe.sim_seed
    )
    benches = []
    for profile in recipe.profiles:
        bench = work_dir / f"bench-{profile}"
        make_benchmark(
            kit / "train.jsonl.gz",
            bench,
            profile=profile,
            rules="official",
            seed=recipe.bench_seed,
            history=recipe.history,
        )
        benches.append(bench)
    return benches


def train_methods(
    bench_dirs: Sequence[Path],
    *,
    methods: Sequence[str],
    semantics: Sequence[str],
    seed: int,
    val_every: int,
    frame_stride: int,
    out_dir: Path,
    training: Mapping[str, Any],
    progress: Callable[[str], None] | None = None,
    workers: int = 1,
) -> list[Path]:
    """Train and write ``<method>-<semantics>.json`` for every pair; returns the files."""
    groups = [g for b in bench_dirs for g in iter_groups(b)]
    fit, val = split_groups(groups, val_every, frame_stride)
    if progress is not None:
        kept = len(fit) + len(val)
        stride = f", {kept} kept by --frame-stride {frame_stride}" if frame_stride > 1 else ""
        progress(f"read {len(groups)} (frame, asker) groups{stride}: {len(fit)} fit, "
                 f"{len(val)} choose thresholds")
    written = []
    with PartWorkers(fit, val, workers) as parts:
        for method in methods:
            for sem in semantics:
                models = train_heads(
                    parts,
                    method=method,
                    semantics=sem,
                    seed=seed,
                    training={**training, "fit_groups": len(fit), "threshold_groups": len(val)},
                    workers=workers,
                    progress=progress,
                )
                written.append(save_models(models, out_dir / f"{method}-{sem}.json"))
                if progress is not None:
                    progress(f"wrote {written[-1]}")
            parts.clear_views()  # a method's views are not reused by the next one
    return written
