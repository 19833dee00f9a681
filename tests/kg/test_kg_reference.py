"""The cheaper small-array steps of issue 11 give the KG and the Q1–Q4 answers the code before
them gave: their former forms are kept here as reference implementations, swapped in for the
current ones, and every KG field, ψ column and answer must be equal bit for bit, on random,
simulated and (when ../shared is present) real development frames."""

from __future__ import annotations

import importlib
from pathlib import Path

import numpy as np
import pytest

from gmark_rdf.errors import InputError
from gmark_rdf.heads.objects import CavState, ObjectTable
from gmark_rdf.heads.retrieval import TASKS, RetrievalConfig, answer_all_from_kg
from gmark_rdf.kg import build_kg
from gmark_rdf.kg.features import compute_features
from gmark_rdf.kg.geometry import (
    compute_box_axes,
    compute_box_outline,
    compute_occluder_sectors,
    compute_shadow_hits,
    compute_shadowing,
)
from gmark_rdf.kg.model import EnrichedKG
from gmark_rdf.perception.detection import get_profile
from gmark_rdf.scene import parse_scene
from tests.conftest import random_scene

trust_module = importlib.import_module("gmark_rdf.kg.trust")
retrieval_module = importlib.import_module("gmark_rdf.heads.retrieval")

DEV = Path(__file__).resolve().parents[3] / "shared" / "data" / "v2vgot_real_dev"
DEV_KIT = DEV / "test_dev.jsonl.gz"


def compute_shadowing_reference(viewpoints, corners, centres, targets, blockers):
    """``kg.geometry.compute_shadowing`` before issue 11: the outline's and the targets' polar
    coordinates in two passes, stacked."""
    outline = np.empty((2, 5, len(centres)))
    outline[:, :4] = corners.transpose(2, 1, 0)
    outline[:, 4] = centres.T
    sectors = compute_occluder_sectors(viewpoints, outline, blockers)
    rel_t = targets.T[:, None] - viewpoints.T[:, :, None]
    target = np.stack((np.arctan2(rel_t[1], rel_t[0]), np.hypot(rel_t[0], rel_t[1])))
    hit = compute_shadow_hits(sectors.take(np.s_[:, None, :]), target)
    return np.where(hit, sectors.centre[1][:, None, :], np.inf)


def answer_points_reference(table: ObjectTable, rows: list[int], cfg: RetrievalConfig):
    """``heads.retrieval.answer_points`` before issue 11: numpy calls per (row, CAV)."""

    def matching(others: tuple[CavState, ...], xy: np.ndarray, radius_m: float):
        best, best_d = None, radius_m
        for cav in others:
            d = float(np.hypot(*(cav.xy - xy)))
            if d < best_d:
                best, best_d = cav, d
        return best

    out = []
    for k in rows:
        xy = table.xy[k]
        cav = matching(table.others, xy, cfg.cav_match_m)
        if cav is None:
            out.append(((float(xy[0]), float(xy[1])), None))
        else:
            out.append(((float(cav.xy[0]), float(cav.xy[1])), cav.agent_id))
    return out


@pytest.mark.parametrize(("n_view", "n_box", "n_target"), [(1, 1, 1), (1, 30, 5), (3, 12, 40),
                                                           (6, 80, 7), (2, 5, 0)])
def test_shadowing_in_one_polar_pass_equals_two(n_view, n_box, n_target):
    rng = np.random.default_rng(n_view * 100 + n_box)
    xy = rng.uniform(-40, 40, (n_box, 2))
    axes = compute_box_axes(rng.uniform(-3.2, 3.2, n_box))
    outline = compute_box_outline(xy, rng.uniform(0.3, 6, n_box), rng.uniform(0.3, 1.5, n_box),
                                  axes)
    corners = outline[:, :4].transpose(2, 1, 0)
    views = rng.uniform(-20, 20, (n_view, 2))
    targets = rng.uniform(-60, 60, (n_target, 2))
    blockers = rng.random((n_view, n_box)) < 0.8
    got = compute_shadowing(views, corners, xy, targets, blockers)
    want = compute_shadowing_reference(views, corners, xy, targets, blockers)
    assert got.shape == (n_view, n_target, n_box)
    np.testing.assert_array_equal(got, want)
    if n_target >= 5:
        assert np.isfinite(got).any()  # the case shadows something


def _random_raws() -> list[dict]:
    return [random_scene(seed, 1 + seed % 6, 4 + (11 * seed) % 60, p_detect=0.8,
                         span_m=(-40, 80)) for seed in range(24)]


def _simulated_raws(tmp: Path) -> list[dict]:
    """Two simulated scenes, realistic detections, one with three history frames."""
    from gmark_rdf.sim.kit import generate_kit, iter_kit_records
    from gmark_rdf.sim.to_scene import frame_to_scene

    generate_kit(out_dir=tmp, n_scenes=2, n_frames=50, seed=3, val_fraction=0.0)
    records = list(iter_kit_records(tmp / "train.jsonl.gz"))
    profile = get_profile("realistic")
    return [frame_to_scene(records[:50], t, profile=profile, history=3, seed=3)
            for t in range(3, 20, 4)] + [
        frame_to_scene(records[50:], t, profile=profile, seed=3) for t in range(0, 20, 5)]


def _real_dev_raws() -> list[dict]:
    if not DEV_KIT.is_file():
        pytest.skip(f"real V2V-GoT-QA development sample absent at {DEV_KIT} (../shared/data)")
    from gmark_rdf.bench.kit import load_kit_frames
    from gmark_rdf.sim.to_scene import frame_to_scene

    by_scene: dict[int, list[dict]] = {}
    for f in load_kit_frames(DEV_KIT):
        by_scene.setdefault(int(f["scene_index"]), []).append(f)
    raws = []
    for records in by_scene.values():
        for t in range(0, len(records), 3):
            try:
                raws.append(frame_to_scene(records, t, profile=get_profile("realistic"),
                                           history=3, seed=1))
            except InputError:
                continue  # a frame without poses (the kit has them only in part)
    assert len(raws) >= 10
    return raws


KG_FIELDS = [f for f in EnrichedKG.__dataclass_fields__ if f not in ("evidence", "temporal")]


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
    if isinstance(a, tuple) and a and isinstance(a[0], np.ndarray):
        return len(a) == len(b) and all(map(_same, a, b))
    if hasattr(a, "__dataclass_fields__"):
        return all(_same(getattr(a, f), getattr(b, f)) for f in a.__dataclass_fields__)
    return bool(a == b)


def _outputs(raw: dict):
    kg = build_kg(parse_scene(raw))
    answers = [
        answer_all_from_kg(kg, a.agent_id, TASKS, RetrievalConfig(semantics=s))
        for a in kg.agents for s in ("official", "corrected")
    ]
    features = [compute_features(kg, a.agent_id).values for a in kg.agents]
    return kg, answers, features


def _check_equal_to_reference(monkeypatch, raws: list[dict]) -> None:
    current = [_outputs(raw) for raw in raws]
    monkeypatch.setattr(trust_module, "compute_shadowing", compute_shadowing_reference)
    monkeypatch.setattr(retrieval_module, "answer_points", answer_points_reference)
    reference = [_outputs(raw) for raw in raws]
    for (kg, answers, features), (kg_ref, answers_ref, features_ref) in zip(
        current, reference, strict=True
    ):
        for name in KG_FIELDS:
            assert _same(getattr(kg, name), getattr(kg_ref, name)), name
        assert answers == answers_ref
        assert all(map(np.array_equal, features, features_ref))
    # the scenes exercise what changed: trust's tested hypotheses and answers at other CAVs
    assert sum(int((kg.trust < 1).sum()) for kg, _, _ in current) > 0
    assert any(o.located_at_agent for _, answers, _ in current for per_asker in answers
               for a in per_asker for o in a.objects)


def test_random_scenes_equal_the_reference(monkeypatch):
    _check_equal_to_reference(monkeypatch, _random_raws())


@pytest.mark.slow
def test_simulated_scenes_equal_the_reference(monkeypatch, tmp_path):
    _check_equal_to_reference(monkeypatch, _simulated_raws(tmp_path))


@pytest.mark.shared_data
def test_real_dev_frames_equal_the_reference(monkeypatch):
    _check_equal_to_reference(monkeypatch, _real_dev_raws())
