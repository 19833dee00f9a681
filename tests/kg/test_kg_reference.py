"""The cheaper small-array steps of issue 11 (four passes) give the KG and the Q1–Q4 answers
the code before them gave: their former forms are kept here as reference implementations,
swapped in for the current ones, and every KG field, ψ column and answer must be equal bit for
bit, on random, simulated and (when ../shared is present) real development frames."""

from __future__ import annotations

import importlib
from dataclasses import replace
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
from gmark_rdf.qa.geometry import Notable, compute_box_corners_bev, compute_occluders
from gmark_rdf.qa.rules import CORRECTED, OFFICIAL
from gmark_rdf.scene import parse_scene
from gmark_rdf.scene.model import AGENT_BODY_SIZE_M
from tests.conftest import random_scene

trust_module = importlib.import_module("gmark_rdf.kg.trust")
retrieval_module = importlib.import_module("gmark_rdf.heads.retrieval")
candidates_module = importlib.import_module("gmark_rdf.heads.candidates")
enrich_module = importlib.import_module("gmark_rdf.kg.enrich")
associate_module = importlib.import_module("gmark_rdf.kg.associate")
qa_geometry = importlib.import_module("gmark_rdf.qa.geometry")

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


def compute_clear_share_reference(viewpoint, boxes, targets, skip):
    """``kg.trust.compute_clear_share`` before issue 11's third pass: one shadow test per
    target, its own box left out of the blockers."""

    def outline(b):
        return compute_box_outline(b[:, 0:2], b[:, 2] / 2, b[:, 3] / 2, compute_box_axes(b[:, 4]))

    corners = outline(boxes)[:, :4].transpose(2, 1, 0)
    target_points = outline(targets)
    open_ = np.hypot(*(boxes[:, 0:2] - viewpoint).T) >= trust_module.COINCIDE_M
    out = np.empty(len(targets))
    for j in range(len(targets)):
        blockers = open_.copy()
        if skip[j] >= 0:
            blockers[skip[j]] = False
        hit = compute_shadowing(
            viewpoint[None], corners, boxes[:, 0:2], target_points[:, :, j].T, blockers[None]
        )
        out[j] = 1.0 - np.isfinite(hit[0]).any(axis=1).mean()
    return out


def _normalize_reference(angles):
    out = angles.copy()
    out[out < -np.pi] += 2 * np.pi
    out[out > np.pi] -= 2 * np.pi
    return out


def _sector_reference(viewpoint, corners, rules):
    ang = np.arctan2(corners[:, 1] - viewpoint[1], corners[:, 0] - viewpoint[0])
    quad = set(((np.where(ang < 0, ang + 2 * np.pi, ang)) / (np.pi / 2)).astype(np.int64) + 1)
    rot = 0.0
    if 2 in quad and 3 in quad:
        if 1 in quad and 4 in quad:
            return None
        if 1 in quad:
            rot = np.pi
        elif 4 in quad:
            rot = 0.0 if rules.wrap_case_without_rotation else np.pi / 2
        else:
            rot = np.pi / 2
    rotated = _normalize_reference(ang + rot)
    dmax = float(np.max(np.linalg.norm(corners - viewpoint, axis=1)))
    return rot, float(rotated.min()), float(rotated.max()), dmax


def compute_occluders_reference(viewpoint, centers, corners, *, rules, limit=3):
    """``qa.geometry.compute_occluders`` before issue 11's third pass: ~15 numpy calls per box
    the sweep visits (its sector), ~6 per occluder (what it shadows)."""
    vp = np.asarray(viewpoint, dtype=np.float64)
    cen = np.asarray(centers, dtype=np.float64).reshape(-1, 2)
    dist = np.linalg.norm(cen - vp, axis=1)
    view = np.arctan2(cen[:, 1] - vp[1], cen[:, 0] - vp[0])
    shadowed = np.zeros(len(cen), dtype=bool)
    occluders = []
    for i in np.argsort(dist, kind="stable"):
        if dist[i] < qa_geometry.OCCLUDER_MIN_DIST_M or shadowed[i]:
            continue
        sector = _sector_reference(vp, np.asarray(corners[i], np.float64), rules)
        if sector is None:
            continue
        occluders.append(int(i))
        rot, lo, hi, dmin = sector
        a = view + rot
        if not rules.view_angle_not_normalized:
            a = _normalize_reference(a)
        shadowed |= (a >= lo) & (a <= hi) & (dist > dmin)
        if len(occluders) == limit:
            break
    return occluders


def with_cav_bodies_reference(table, radius_m=2.0):
    """``heads.objects.with_cav_bodies`` before issue 11's third pass: a numpy distance array
    per other CAV."""
    n = len(table)
    xy = table.xy
    missing = []
    for c in sorted(table.others, key=lambda c: c.agent_id):
        d = np.linalg.norm(xy - c.xy, axis=1) if n else np.empty(0)
        if n and d.min() < radius_m:
            k = int(d.argmin())
            if not np.array_equal(xy[k], c.xy):
                xy = xy.copy() if xy is table.xy else xy
                xy[k] = c.xy
        else:
            missing.append(c)
    if not missing:
        return table if xy is table.xy else replace(table, xy=xy)
    m = len(missing)
    vel = np.array(
        [c.velocity_mps if c.velocity_mps is not None else (np.nan, np.nan) for c in missing],
        dtype=np.float64,
    ).reshape(m, 2)
    return replace(
        table,
        xy=np.vstack([xy, [c.xy for c in missing]]),
        velocity_mps=np.vstack([table.velocity_mps, vel]),
        size_m=np.vstack([table.size_m, np.tile(AGENT_BODY_SIZE_M, (m, 1))]),
        yaw_rad=np.append(table.yaw_rad, [c.yaw_rad for c in missing]),
        confidence=np.append(table.confidence, np.ones(m)),
        visible=np.append(table.visible, np.ones(m, dtype=bool)),
        history=(*table.history, *(np.empty((0, 3)) for _ in missing)),
        labels=(*table.labels, *(f"agent:{c.agent_id}" for c in missing)) if table.labels else (),
        body_of=(*(table.body_of or ("",) * n), *(c.agent_id for c in missing)),
    )


def compute_future_samples_reference(asker, horizon_s=3.0):
    """``heads.candidates.compute_future_samples`` before issue 11's third pass."""
    t = 0.1 * np.arange(1, 31) * (horizon_s / 3.0)
    if len(asker.plan_xy) == 0:
        return np.repeat(asker.xy[None], 30, axis=0)
    times = asker.plan_dt_s * np.arange(len(asker.plan_xy) + 1)
    pts = np.vstack([asker.xy, asker.plan_xy])
    return np.stack([np.interp(t, times, pts[:, 0]), np.interp(t, times, pts[:, 1])], axis=1)


def compute_notable_ranking_reference(te30, centers, ids, asker_xy, *, rules, asker_heading=None,
                                      radius_m=10.0):
    """``qa.geometry.compute_notable_ranking`` before issue 11's third pass."""
    cen = np.asarray(centers, dtype=np.float64).reshape(-1, 2)
    te = np.asarray(te30, dtype=np.float64).reshape(-1, 2)
    if len(cen) == 0 or len(te) == 0:
        return []
    ax, ay = float(asker_xy[0]), float(asker_xy[1])
    d = np.linalg.norm(cen[:, None, :] - te[None, :, :], axis=2)
    step = d.argmin(axis=1)
    dmin = d[np.arange(len(cen)), step]
    gx, gy = cen[:, 0], cen[:, 1]
    if rules.asker_exclusion_quirk:
        near = np.hypot(gx - ax - ay, gy - ay) < 2.0
    else:
        near = np.hypot(gx - ax, gy - ay) < 2.0
    if rules.behind_along_ego_x or asker_heading is None:
        behind = gx < ax
    else:
        behind = (gx - ax) * asker_heading[0] + (gy - ay) * asker_heading[1] < 0
    ok = (dmin < radius_m) & ~near & ~behind
    best = {}
    for i in sorted(np.flatnonzero(ok).tolist(), key=lambda i: (int(step[i]), float(dmin[i]))):
        oid = int(ids[i])
        if oid not in best or float(dmin[i]) < best[oid].distance_m:
            best[oid] = Notable(
                index=i, object_id=oid, distance_m=float(dmin[i]), step=int(step[i])
            )
    return sorted(best.values(), key=lambda n: n.distance_m)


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


def _random_boxes(seed: int, n: int) -> np.ndarray:
    """(n, 5) boxes x, y, length, width, yaw around the origin: long ones surround it or straddle
    the ±pi cut, so every rotation case of the sector occurs."""
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-30, 30, (n, 2)), rng.uniform(0.5, 12, n),
                            rng.uniform(0.5, 4, n), rng.uniform(-4, 4, n)])


@pytest.mark.parametrize("loop", [True, False])
def test_occluders_equal_the_per_box_sweep(monkeypatch, loop):
    if not loop:
        monkeypatch.setattr(qa_geometry, "LOOP_OCCLUDER_BOXES", -1)
    n_occluders = 0
    for seed in range(300):
        n = seed % 40
        boxes = _random_boxes(seed, n)
        vp = np.random.default_rng(seed).uniform(-5, 5, 2) if seed % 3 else np.zeros(2)
        corners = compute_box_corners_bev(boxes) if n else np.empty((0, 4, 2))
        for rules in (OFFICIAL, CORRECTED):
            for limit in (3, 6, 100):
                got = compute_occluders(vp, boxes[:, :2], corners, rules=rules, limit=limit)
                want = compute_occluders_reference(vp, boxes[:, :2], corners, rules=rules,
                                                   limit=limit)
                assert got == want, (seed, rules, limit)
                n_occluders += len(got)
    assert n_occluders > 1000  # the boxes do occlude


def test_python_corners_equal_the_array_corners():
    for seed in range(50):
        boxes = _random_boxes(seed, 1 + seed % 30)
        loop = [qa_geometry.box_corners_one(*b) for b in boxes.tolist()]
        np.testing.assert_array_equal(np.array(loop), compute_box_corners_bev(boxes))


def test_clear_share_equals_one_shadow_test_per_target():
    tested = 0
    for seed in range(300):
        rng = np.random.default_rng(seed)
        n, m = 1 + seed % 40, 1 + seed % 7
        boxes = _random_boxes(seed, n)
        vp = boxes[rng.integers(n), :2] if seed % 2 else rng.uniform(-5, 5, 2)
        own = rng.integers(0, n, m)
        skip = np.where(rng.random(m) < 0.7, own, -1)
        targets = np.where((skip >= 0)[:, None], boxes[own], _random_boxes(seed + 1, m))
        got = trust_module.compute_clear_share(vp, boxes, targets, skip)
        want = compute_clear_share_reference(vp, boxes, targets, skip)
        assert got.dtype == want.dtype
        np.testing.assert_array_equal(got, want)
        tested += int(((got > 0) & (got < 1)).sum())
    assert tested > 50  # partly shadowed targets occur


@pytest.mark.parametrize("weights", ["precision", "confidence"])
def test_fused_pairs_on_floats_equal_the_arrays(monkeypatch, weights):
    """Association's fusion on Python floats (no cluster above two members) against the array
    path, on 1- and 2-CAV random scenes (merged pairs, candidates, scenes without any merge)."""
    from gmark_rdf.kg.associate import associate
    from gmark_rdf.kg.config import AssociationConfig
    from gmark_rdf.kg.evidence import build_local_evidence

    cfg = AssociationConfig(position_weights=weights)
    evidence = [build_local_evidence(parse_scene(random_scene(
        seed, 1 + seed % 3 // 2, 1 + seed % 45, p_detect=0.8, span_m=(-40, 80))))
        for seed in range(120)]
    fused = [associate(ev, cfg) for ev in evidence]
    monkeypatch.setattr(associate_module, "_fuse_pairs", associate_module._fuse_arrays)
    pairs = 0
    for ev, got in zip(evidence, fused, strict=True):
        want = associate(ev, cfg)
        assert _same(got, want)
        assert all(getattr(got, f).shape == getattr(want, f).shape for f in
                   ("xy", "size_m", "confidence", "yaw_rad", "spread_m", "cluster_of"))
        pairs += sum(len(m) == 2 for m in got.support)
    assert pairs > 300  # merges occur


def test_clear_share_reusing_visibility_sectors_equals_its_own():
    """Trust's clear share from visibility's sectors (blockers: outside the box by 0.5 m, 2 m
    away) equals the one that computes every sector itself, boxes holding the viewpoint too."""
    from gmark_rdf.kg.geometry import compute_points_outside_boxes, sectors_from_polar

    reused = 0
    for seed in range(300):
        rng = np.random.default_rng(seed)
        n, m = 1 + seed % 40, 1 + seed % 7
        boxes = _random_boxes(seed, n)
        vp = boxes[rng.integers(n), :2] + rng.uniform(-1, 1, 2) if seed % 2 else np.zeros(2)
        polar = trust_module.compute_outline_polar(vp, boxes)
        axes = compute_box_axes(boxes[:, 4])
        blockers = compute_points_outside_boxes(vp[None], boxes[:, :2], boxes[:, 2] / 2,
                                                boxes[:, 3] / 2, axes, 0.5)
        blockers &= polar[1, 4] >= trust_module.COINCIDE_M
        sectors = sectors_from_polar(polar[:, None], blockers).take(0)
        targets = rng.integers(0, n, m)
        skip = np.where(rng.random(m) < 0.7, targets, -1)
        got = trust_module.clear_share_from_polar(polar, polar[:, :, targets], skip, sectors)
        want = trust_module.clear_share_from_polar(polar, polar[:, :, targets], skip)
        np.testing.assert_array_equal(got, want)
        reused += int((~blockers[0] & (polar[1, 4] >= trust_module.COINCIDE_M)).sum())
    assert reused > 20  # boxes that hold the viewpoint but are no blockers occur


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
    monkeypatch.setattr(trust_module, "compute_clear_share", compute_clear_share_reference)
    compute_trust = trust_module.compute_trust  # without enrichment's polar outlines

    def compute_trust_from_scratch(*args, outline_polar=None, outline_sectors=None, **kwargs):
        return compute_trust(*args, **kwargs)

    monkeypatch.setattr(enrich_module, "compute_trust", compute_trust_from_scratch)
    monkeypatch.setattr(candidates_module, "LOOP_OCCLUDER_BOXES", -1)
    monkeypatch.setattr(candidates_module, "compute_occluders", compute_occluders_reference)
    monkeypatch.setattr(candidates_module, "compute_future_samples",
                        compute_future_samples_reference)
    monkeypatch.setattr(candidates_module, "compute_notable_ranking",
                        compute_notable_ranking_reference)
    monkeypatch.setattr(retrieval_module, "with_cav_bodies", with_cav_bodies_reference)
    monkeypatch.setattr(enrich_module, "LOOP_SHADOW_TESTS", -1)  # visibility's array blockers
    monkeypatch.setattr(retrieval_module, "answer_points", answer_points_reference)
    monkeypatch.setattr(associate_module, "_fuse_pairs", associate_module._fuse_arrays)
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
