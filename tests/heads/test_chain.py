"""The chain's per-view caches: each row's learned motion is predicted once per view, and the
answers are those of predicting every node's rows anew."""

from __future__ import annotations

from pathlib import Path

import pytest

from gmark_rdf.bench.baselines import build_method_view
from gmark_rdf.bench.records import load_questions
from gmark_rdf.bench.run import answer_frame, bench_config, load_manifest, read_bench_scene
from gmark_rdf.heads import chain
from gmark_rdf.heads.chain import HeadsConfig
from gmark_rdf.heads.learned.model_file import load_models
from gmark_rdf.heads.retrieval import RetrievalConfig
from gmark_rdf.scene import parse_scene


def _frames(bench: Path, n: int) -> list[tuple[dict, dict[int, object]]]:
    manifest = load_manifest(bench)
    files = {(s["scenario_index"], s["local_timestamp_index"]): s["file"]
             for s in manifest["scenes"]}
    groups: dict[tuple[int, int, str], dict[int, object]] = {}
    for r in load_questions(bench / manifest["questions"]):
        groups.setdefault((r.scenario_index, r.local_timestamp_index, r.asker_cav_id), {})[
            r.node] = r
    return [(read_bench_scene(bench / files[k[:2]]), groups[k]) for k in sorted(groups)[:n]]


def _learned(models: Path) -> HeadsConfig:
    """The learned heads of the ``trained_models`` fixture (corrected semantics)."""
    return bench_config(heads="learned", retrieval=RetrievalConfig(semantics="corrected"),
                        models=load_models(models / "gmark-corrected.json"))


@pytest.mark.slow
def test_each_row_is_predicted_once_per_view_and_the_answers_do_not_change(
    trained_models: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    cfg = _learned(trained_models)
    frames = _frames(trained_models.parent / "bench", 40)  # the fixture's bench
    asked: list[tuple[object, list[int]]] = []  # (table, rows): the tables kept alive
    rows_of = chain.compute_motion_rows

    def counted(table, kg, rows):
        asked.append((table, list(rows)))
        return rows_of(table, kg, rows)

    monkeypatch.setattr(chain, "compute_motion_rows", counted)

    def run() -> list[dict]:
        return [answer_frame(raw, records, "gmark", cfg, parse_scene(raw))
                for raw, records in frames]

    cached = run()
    per_view: dict[int, list[int]] = {}
    for table, rows in asked:
        per_view.setdefault(id(table), []).extend(rows)
    assert all(len(rows) == len(set(rows)) for rows in per_view.values())
    n_cached = sum(len(r) for _, r in asked)
    asked.clear()
    original = chain._motion_predictor
    monkeypatch.setattr(chain, "_motion_predictor", lambda v, c, _cache: original(v, c, {}))
    assert run() == cached
    assert n_cached <= sum(len(r) for _, r in asked)


@pytest.mark.slow
def test_a_views_motion_predictor_computes_only_rows_it_has_not_predicted(
    trained_models: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    cfg = _learned(trained_models)
    raw, _ = _frames(trained_models.parent / "bench", 1)[0]
    view = build_method_view(raw, "gmark", asker_id="ego", parsed=parse_scene(raw))
    n = len(view.table)
    assert n >= 4
    asked: list[list[int]] = []
    rows_of = chain.compute_motion_rows
    monkeypatch.setattr(chain, "compute_motion_rows",
                        lambda t, kg, rows: asked.append(list(rows)) or rows_of(t, kg, rows))
    cache: dict[str, object] = {}
    predict = chain._motion_predictor(view, cfg, cache)
    assert predict is not None
    first = predict(view.table, [2, 0, 2])
    later = chain._motion_predictor(view, cfg, cache)  # NQ7 / NQ9: the same view's cache
    assert later is not None
    every = later(view.table, list(range(n)))
    assert asked == [[2, 0], [1, *range(3, n)]]
    alone = chain._motion_predictor(view, cfg, {})
    assert alone is not None
    assert first == [every[2], every[0], every[2]] and every == alone(view.table, list(range(n)))
