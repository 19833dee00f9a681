"""Training the learned heads: fit, choose thresholds on data the models did not see, write files.

    train_heads(train_groups, val_groups, method=..., semantics=..., seed=...) -> HeadModels
    choose_thresholds / choose_override_threshold / choose_hold_threshold

Thresholds follow the official metrics. Q1–Q4: the acceptance model is fitted on every scene
(``train`` and ``val``) and its thresholds are chosen on out-of-fold probabilities (three folds by
scene, ``fit_retrieval_cv``): Q1–Q3 the mean over τ ∈ {0.5, 1, 2, 4} m of the micro F1, Q4 that
and its existence F1 (see ``choose_thresholds``). The other heads are fitted on ``train`` and
their thresholds chosen on ``val`` (scenes never used to fit them): Q5/Q7 action and Q8 accuracy,
Q9 the collision rate, then L2.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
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

Item = tuple[str, np.ndarray, int, list[tuple[float, float]]]
CV_FOLDS = 3


def fit_retrieval_cv(
    data: RetrievalData, seed: int, folds: int = CV_FOLDS
) -> tuple[TreeEnsemble, dict[str, float]]:
    """The acceptance model fitted on all of ``data`` and thresholds chosen on out-of-fold
    probabilities: scenes split into ``folds`` by scenario index, each fold scored by a model
    fitted on the others. A held-out split of a few scenes chose thresholds that did not carry
    to other scenes (Q3's F1 over thresholds is flat and noisy on ~250 objects); every
    training scene scored once is what a threshold can rely on."""
    x, y = data.stacked()
    fold = data.row_scenes() % folds
    p = np.zeros(len(x))
    for f in range(folds):
        test = fold == f
        if test.any() and (~test).any():
            p[test] = fit_retrieval(x[~test], y[~test], seed).predict_proba(x[test])[:, 1]
    return fit_retrieval(x, y, seed), choose_thresholds(p, data)



def choose_thresholds(
    p: np.ndarray, data: RetrievalData, grid: Sequence[float] = tuple(np.linspace(0.05, 0.95, 19))
) -> dict[str, float]:
    """Per task, the threshold on the acceptance probability that maximises the split's score
    (ties: the lower threshold): the mean F1 over the official distance thresholds (Q1–Q3:
    greedy one-to-one, d < τ); for Q4, whose official localisation F1 only counts samples where
    both sides assert an object, the mean of that and the existence F1 — localisation alone
    would reward answering "There is no notable object" whenever unsure. NQ5's threshold (at
    least Q4's: NQ5 answers for objects NQ4 accepted) is Q4's probability scored against the NQ5
    references by the one-to-one F1, which a doubtful extra object costs, unlike Q4's any-match
    localisation (``heads.learned.retrieval``)."""
    out = {}
    for task in TASKS:
        items = [it for it in data.items if it[0] == task]
        score = _q4_score if task == "q4" else _grounding_score
        best = max(grid, key=lambda thr: (round(score(_picked(p, items, thr)), 12), -thr))
        out[task] = float(best)
    if data.nq5_items:
        above = [thr for thr in grid if thr >= out["q4"]]
        out["q5"] = float(max(above, key=lambda thr: (
            round(_grounding_score(_picked(p, data.nq5_items, thr)), 12), -thr)))
    return out


def _picked(p: np.ndarray, items: list[Item], thr: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """(predicted points, reference points) per item: the 3 most probable candidates >= thr."""
    out = []
    for _, points, start, ref in items:
        pk = p[start : start + len(points)]
        order = [i for i in np.argsort(-pk, kind="stable") if pk[i] >= thr][:3]
        out.append((points[order], np.asarray(ref, dtype=np.float64).reshape(-1, 2)))
    return out


def _grounding_score(pairs: list[tuple[np.ndarray, np.ndarray]]) -> float:
    n_pred = sum(len(pr) for pr, _ in pairs)
    n_gt = sum(len(g) for _, g in pairs)
    hits = dict.fromkeys(DISTANCE_THRESHOLDS_M, 0)
    for pred, gt in pairs:
        for _, _, d in compute_greedy_matches(pred, gt):
            for tau in DISTANCE_THRESHOLDS_M:
                hits[tau] += int(d < tau)
    return float(
        np.mean([compute_prf(hits[t], n_pred, hits[t], n_gt).f1 for t in DISTANCE_THRESHOLDS_M])
    )


def _q4_score(pairs: list[tuple[np.ndarray, np.ndarray]]) -> float:
    exist = compute_existence(
        np.array([len(g) > 0 for _, g in pairs]), np.array([len(pr) > 0 for pr, _ in pairs])
    )
    both = [(pr, g) for pr, g in pairs if len(pr) and len(g)]
    f1 = []
    for tau in DISTANCE_THRESHOLDS_M:
        counts = [compute_any_match_counts(pr, g, tau) for pr, g in both]
        ok_p, ok_g = sum(c[0] for c in counts), sum(c[1] for c in counts)
        n_p, n_g = sum(len(pr) for pr, _ in both), sum(len(g) for _, g in both)
        f1.append(compute_prf(ok_p, n_p, ok_g, n_g).f1 if both else 0.0)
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


def _medians(x: np.ndarray) -> tuple[float, ...]:
    """Each column's median over the training rows (0 for a head without rows)."""
    if not len(x):
        return tuple(0.0 for _ in range(x.shape[1]))
    return tuple(float(v) for v in np.median(x, axis=0))


_SHARED: dict[str, Any] = {}  # what forked data workers read (set before the pool starts)


def _chunks(n: int, parts: int) -> list[range]:
    size = -(-n // parts) if n else 0
    return [range(i, min(n, i + size)) for i in range(0, n, size)] if size else []


def _phase1(part: range) -> tuple[RetrievalData, RetrievalData, MotionData, MotionData, Any, Any]:
    train, val = _SHARED["train"], _SHARED["val"]
    method, semantics, split = _SHARED["method"], _SHARED["semantics"], _SHARED["split"]
    fit = [train[i] for i in part if i < split]
    held = [val[i - split] for i in part if i >= split]
    return (
        build_retrieval_data(fit, method, semantics),
        build_retrieval_data(held, method, semantics),
        build_motion_data(fit, method),
        build_motion_data(held, method),
        (build_notability_data(fit, method, semantics), build_control_data(fit, method)),
        build_control_data(held, method),
    )


def _phase2(part: range) -> tuple[TrajectoryData, TrajectoryData]:
    train, val, method, split = (
        _SHARED["train"],
        _SHARED["val"],
        _SHARED["method"],
        _SHARED["split"],
    )
    model = _SHARED["motion"]

    def predictor_of(view: MethodView) -> Any:
        return learned_motion_predictor(model, view.kg)

    fit = [train[i] for i in part if i < split]
    held = [val[i - split] for i in part if i >= split]
    return (
        build_trajectory_data(fit, method, predictor_of),
        build_trajectory_data(held, method, predictor_of),
    )


def _run_parts(fn: Any, n: int, workers: int) -> list[Any]:
    """``fn`` over contiguous parts of the groups, in order (forked workers when > 1): the
    concatenation equals one serial pass."""
    parts = _chunks(n, max(1, workers))
    if workers <= 1 or len(parts) <= 1:
        return [fn(p) for p in parts]
    import multiprocessing

    with multiprocessing.get_context("fork").Pool(len(parts)) as pool:
        return pool.map(fn, parts)


def train_heads(
    train: Sequence[Group],
    val: Sequence[Group],
    *,
    method: str,
    semantics: str,
    seed: int,
    training: Mapping[str, Any] | None = None,
    workers: int = 1,
) -> HeadModels:
    """Fit every learned head of ``method`` on ``train``; thresholds on ``val``. The feature
    rows are built by ``workers`` forked processes (the same rows, in the same order); models
    are fitted with one thread (scikit-learn's OpenMP threads spin-wait: on a shared 2-core
    machine two threads fit a 12,500-row model in 20 s, one in 2.7 s — and one thread gives the
    same bytes on any machine)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        return _train_heads(
            train,
            val,
            method=method,
            semantics=semantics,
            seed=seed,
            training=training,
            workers=workers,
        )


def _train_heads(
    train: Sequence[Group],
    val: Sequence[Group],
    *,
    method: str,
    semantics: str,
    seed: int,
    training: Mapping[str, Any] | None,
    workers: int,
) -> HeadModels:
    n = len(train) + len(val)
    _SHARED.update(
        train=list(train), val=list(val), method=method, semantics=semantics, split=len(train)
    )
    try:
        p1 = _run_parts(_phase1, n, workers)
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
        accept, thresholds = fit_retrieval_cv(ret_all, seed)
        x, _ = ret_all.stacked()
        mx, along, across, action = mot.stacked()
        motion_model = fit_motion(mx, along, across, action, seed)
        vmx, _, _, vaction = mot_val.stacked()
        motion_model = replace(
            motion_model,
            action_threshold=choose_override_threshold(
                motion_model.action, vmx, mot_val.rule_actions(), vaction
            ),
        )
        ctl = fit_control(cx, speed, steering, seed)
        ctl = replace(
            ctl,
            speed_threshold=choose_override_threshold(
                ctl.speed, vx, vx[:, CONTROL_FEATURES.index("held_speed")], vspeed
            ),
            steering_threshold=choose_override_threshold(
                ctl.steering, vx, vx[:, CONTROL_FEATURES.index("held_steering")], vsteer
            ),
        )
        _SHARED["motion"] = motion_model
        p2 = _run_parts(_phase2, n, workers)
    finally:
        _SHARED.clear()
    tdata, tval = merge_trajectory([p[0] for p in p2]), merge_trajectory([p[1] for p in p2])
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
        notability=fit_notability(nx, ny, seed),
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
    progress: Any = None,
    workers: int = 1,
) -> list[Path]:
    """Train and write ``<method>-<semantics>.json`` for every pair; returns the files."""
    groups = [g for b in bench_dirs for g in iter_groups(b)]
    fit, val = split_groups(groups, val_every, frame_stride)
    written = []
    for method in methods:
        for sem in semantics:
            models = train_heads(
                fit,
                val,
                method=method,
                semantics=sem,
                seed=seed,
                training={**training, "fit_groups": len(fit), "threshold_groups": len(val)},
                workers=workers,
            )
            written.append(save_models(models, out_dir / f"{method}-{sem}.json"))
            if progress is not None:
                progress(written[-1])
        for g in groups:  # a method's views are not reused by the next one
            g.views.clear()
    return written
