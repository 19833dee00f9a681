"""``gmark train`` on a tiny simulated bench: model files, their checks, determinism, no leaks."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gmark_rdf.bench.run import bench_config, run_benchmark
from gmark_rdf.bench.train_data import (
    build_control_data,
    build_notability_data,
    build_retrieval_data,
    build_trajectory_data,
    iter_groups,
)
from gmark_rdf.cli.main import main
from gmark_rdf.errors import ConfigError, InputError
from gmark_rdf.heads.learned import model_file
from gmark_rdf.heads.learned.model_file import load_models
from gmark_rdf.heads.learned.motion import compute_motion_rows


@pytest.fixture(scope="module")
def bench(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("train")
    kit = root / "kit"
    args = ["sim", "--scenes", "4", "--frames", "50", "--seed", "3", "--out", str(kit)]
    assert main([*args, "--val-fraction", "0"]) == 0
    out = root / "bench"
    assert main(["bench", "make", "--kit", str(kit / "train.jsonl.gz"), "--profile", "realistic",
                 "--seed", "0", "--history", "3", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def trained(bench: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("models")
    assert main(["train", "--bench", str(bench), "--method", "gmark", "late-fusion",
                 "--semantics", "official", "--val-every", "2", "--workers", "2",
                 "--out", str(out)]) == 0
    return out


def test_train_writes_one_json_file_per_method_with_every_head(trained: Path) -> None:
    files = sorted(p.name for p in trained.iterdir())
    assert files == ["gmark-official.json", "late-fusion-official.json"]
    d = json.loads((trained / "gmark-official.json").read_text())
    assert d["format"] == model_file.FORMAT and d["method"] == "gmark"
    assert set(d["heads"]) == {"retrieval", "motion", "notability", "control", "trajectory"}
    assert d["code_hash"] == model_file.code_hash()
    assert {"numpy", "scikit-learn", "python"} <= set(d["versions"])
    assert d["training"]["seed"] == 0 and d["training"]["fit_groups"] > 0
    for head, names in model_file.FEATURE_NAMES.items():
        assert d["heads"][head]["features"] == list(names)


def test_training_again_writes_the_same_bytes(bench: Path, trained: Path, tmp_path: Path) -> None:
    """Same seed and data, another number of worker processes: the same model file."""
    assert main(["train", "--bench", str(bench), "--method", "gmark", "--semantics", "official",
                 "--val-every", "2", "--workers", "1", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "gmark-official.json").read_bytes() == (
        trained / "gmark-official.json"
    ).read_bytes()


def test_a_model_file_for_other_code_is_a_clear_error(trained: Path, tmp_path: Path) -> None:
    d = json.loads((trained / "gmark-official.json").read_text())
    for change, match in (
        ({"code_hash": "0" * 64}, "other feature or query code"),
        ({"format": "pickle"}, "not a gmark model file"),
    ):
        p = tmp_path / "m.json"
        p.write_text(json.dumps({**d, **change}))
        with pytest.raises(ConfigError, match=match):
            load_models(p)
    d["heads"]["motion"]["features"] = ["x_m"]
    (tmp_path / "m.json").write_text(json.dumps(d))
    with pytest.raises(ConfigError, match="motion head's feature names"):
        load_models(tmp_path / "m.json")
    (tmp_path / "m.json").write_text("{not json")
    with pytest.raises(ConfigError, match="not JSON"):
        load_models(tmp_path / "m.json")
    with pytest.raises(ConfigError, match="cannot read"):
        load_models(tmp_path / "missing.json")


def test_bench_run_with_the_learned_heads(bench: Path, trained: Path) -> None:
    for method in ("gmark", "late-fusion"):
        models = load_models(trained / f"{method}-official.json")
        run = run_benchmark(bench, method, bench_config(heads="learned", models=models))
        rules = run_benchmark(bench, method, bench_config(heads="rules"))
        assert run.heads == "learned" and len(run.outputs) == len(rules.outputs)
        assert run.report.to_dict()["nq4"]["n_samples"] > 0
    code = main(["bench", "run", "--bench", str(bench), "--method", "gmark", "--models",
                 str(trained), "--out", str(bench / "run")])
    assert code == 0
    label = json.loads((bench / "run" / "results.json").read_text())["runs"][0]["label"]
    assert "learned heads" in label


def test_no_feature_reads_an_answer_field(bench: Path) -> None:
    """Every feature matrix is the same when every reference field of every record is replaced
    (answers, distances, future strings, suggested classes): those are labels, never inputs."""
    groups = list(iter_groups(bench))[:40]

    def features(gs: list) -> list[np.ndarray]:
        return [
            build_retrieval_data(gs, "gmark", "official").stacked()[0],
            *(  # every row of the table: which rows train depends on labels, not the features
                compute_motion_rows(v.table, v.kg, list(range(len(v.table)))).x
                for v in (g.view("gmark", 5) for g in gs)
            ),
            build_notability_data(gs, "gmark", "official")[0],
            build_control_data(gs, "gmark")[0],
            build_trajectory_data(gs, "gmark").x,
        ]

    def scrubbed(r):  # type: ignore[no-untyped-def]
        fake = (
            "There is a car at (1.0,2.0) moving forward. "
            "The predicted future trajectory is [(3.0,4.0)]. "
        )
        return replace(
            r,
            answer=fake,
            distance_to_waypoint=None,
            future_time=None,
            future_trajectory_str_in_ego="[(0.0,0.0)]",
            future_trajectory_str_in_self="[(0.0,0.0)]",
            suggested_speed_idx=0 if r.suggested_speed_idx is not None else None,
            suggested_steering_idx=0 if r.suggested_steering_idx is not None else None,
            dist=0.0,
            angle=0.0,
        )

    fresh = [replace(g, records={n: scrubbed(r) for n, r in g.records.items()}, views={})
             for g in groups]
    for a, b in zip(features(groups), features(fresh), strict=True):
        if len(a) and len(b):
            assert np.array_equal(a, b, equal_nan=True)


def test_ablations_keep_the_heads_and_lose_their_evidence(bench: Path, trained: Path) -> None:
    """The KG method with its own models, answered from less: each ablation runs, and dropping
    the partners' detections changes answers."""
    from gmark_rdf.bench.baselines import ABLATIONS

    models = load_models(trained / "gmark-official.json")
    assert set(models.medians) == {"retrieval", "motion", "notability", "control", "trajectory"}
    cfg = bench_config(heads="learned", models=models)
    full = run_benchmark(bench, "gmark", cfg)
    outs = {}
    for name in ABLATIONS:
        run = run_benchmark(bench, "gmark", cfg, ablation=name)
        assert run.ablation == name and len(run.outputs) == len(full.outputs)
        outs[name] = run.outputs
    assert outs["no-partner-evidence"] != full.outputs
    with pytest.raises(InputError, match="ablation"):
        run_benchmark(bench, "late-fusion", cfg, ablation="no-provenance")


#: modules the learned heads import that hold no computation a tree reads (types, the file
#: format itself, the tree evaluator): a change there cannot shift a feature
UNHASHED = {"heads/learned/forest.py", "heads/learned/model_file.py", "kg/model.py",
            "scene/model.py", "errors.py", "resources.py"}


def test_code_hash_covers_every_module_the_learned_heads_import() -> None:
    """A rule module the trees build on (the motion rule a residual is added to, the classes an
    override keeps) changes what a model means, so it must change the hash too. Checked for
    what the learned heads import themselves; the KG pipeline below them (association,
    evidence) is versioned by the package, not the hash."""
    import ast

    root = Path(model_file.__file__).parents[2]
    seen: set[str] = set()
    for path in (root / "heads" / "learned").glob("*.py"):
        seen.add(rel := path.relative_to(root).as_posix())
        for node in ast.walk(ast.parse((root / rel).read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("gmark_rdf."):
                mod = node.module.removeprefix("gmark_rdf.").replace(".", "/")
                if (root / mod).is_dir():  # from gmark_rdf.heads.learned import motion, ...
                    seen.update(f"{mod}/{a.name}.py" for a in node.names
                                if (root / mod / f"{a.name}.py").is_file())
                else:
                    seen.add(f"{mod}.py")
    seen.discard("heads/learned/__init__.py")
    missing = sorted(seen - set(model_file.HASHED_MODULES) - UNHASHED)
    assert not missing, f"add to HASHED_MODULES (or UNHASHED with a reason): {missing}"


def test_nq5_threshold_drops_what_q4_only_just_accepted() -> None:
    """A second candidate that Q4's any-match localisation rewards but that NQ5's one-to-one
    matching pairs with a far reference object: NQ5's threshold rises above it, Q4's does not."""
    from gmark_rdf.bench.train import choose_thresholds
    from gmark_rdf.bench.train_data import RetrievalData

    data = RetrievalData()
    points = np.array([[0.0, 0.0], [10.0, 0.0]])
    for g in range(10):
        data.items.append(("q4", points, 2 * g, [(0.0, 0.0), (10.0, 0.0)]))
        data.nq5_items.append(("q5", points, 2 * g, [(0.0, 0.0), (40.0, 0.0)]))
    p = np.tile([0.9, 0.5], 10)
    thr = choose_thresholds(p, data)
    assert thr["q4"] == pytest.approx(0.05) and thr["q5"] == pytest.approx(0.55)
    assert "q5" not in choose_thresholds(p, replace(data, nq5_items=[]))


def test_nq5_threshold_prefers_the_lower_pair_distance_when_f1_is_as_good() -> None:
    """A second candidate that is right in one sample and wrong in another (paired by the official
    greedy matching with a reference 30 m away): F1 barely moves (0.9904 with it, 0.9903 without),
    the pair distance does; NQ5's threshold leaves the doubtful candidates out."""
    from gmark_rdf.bench.train import NQ5_F1_SLACK, choose_thresholds
    from gmark_rdf.bench.train_data import RetrievalData

    data = RetrievalData()
    p: list[float] = []
    for _ in range(100):  # one sure, right object
        data.nq5_items.append(("q5", np.array([[0.0, 0.0]]), len(p), [(0.0, 0.0)]))
        p.append(0.9)
    two = np.array([[0.0, 0.0], [10.0, 0.0]])
    for ref in ([(0.0, 0.0), (10.0, 0.0)], [(0.0, 0.0), (40.0, 0.0)]):  # second right / wrong
        data.nq5_items.append(("q5", two, len(p), ref))
        p += [0.9, 0.5]
    data.items.extend(("q4", pts, start, ref) for _, pts, start, ref in data.nq5_items)
    thr = choose_thresholds(np.asarray(p), data)
    assert NQ5_F1_SLACK > 0.0001 and thr["q4"] == pytest.approx(0.05)
    assert thr["q5"] == pytest.approx(0.55)


def test_thresholds_maximise_the_score_smoothed_over_the_grid() -> None:
    """A lone spike of the score (one grid point a hair above a plateau whose neighbours fall
    away) loses to the middle of a broad plateau: each point is scored with its neighbours."""
    from gmark_rdf.bench.train import _smoothed

    assert _smoothed([1.0, 2.0, 3.0]) == pytest.approx([1.5, 2.0, 2.5])
    grid = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]
    raw = [0.80, 0.90, 0.90, 0.90, 0.70, 0.901, 0.70]
    smooth = _smoothed(raw)
    assert max(range(7), key=lambda i: raw[i]) == 5  # the spike at 0.6
    assert grid[max(range(7), key=lambda i: (smooth[i], -grid[i]))] == 0.3


def test_choose_thresholds_takes_the_plateau_not_the_spike() -> None:
    """Q1's F1 over the grid: a plateau over 0.10–0.40 and, at 0.50 alone, a spike above it (a
    wrong object just below 0.50 between right ones just below 0.45 and 0.55). The raw maximum
    — what choose_thresholds took before — is 0.50; the smoothed choice lies on the plateau."""
    from gmark_rdf.bench.train import _PrefixTable, choose_thresholds
    from gmark_rdf.bench.train_data import RetrievalData

    data = RetrievalData()
    p: list[float] = []

    def item(prob: float, right: bool, times: int) -> None:
        for _ in range(times):
            data.items.append(("q1", np.array([[0.0, 0.0]]), len(p), [(0.0, 0.0)] if right else []))
            p.append(prob)

    item(0.9, True, 20)  # answered at every threshold, right
    item(0.08, False, 1)  # wrong below 0.10: the plateau starts there
    item(0.42, True, 1)
    item(0.47, False, 2)
    item(0.52, True, 2)
    grid = [0.05, 0.10, 0.15, 0.20, 0.25, 0.30, 0.35, 0.40, 0.45, 0.50, 0.55, 0.60]
    table = _PrefixTable(np.asarray(p), data.items, any_match=False)
    raw = [table.grounding_score(thr) for thr in grid]
    assert max(range(len(grid)), key=lambda i: (round(raw[i], 12), -grid[i])) == grid.index(0.50)
    thr = choose_thresholds(np.asarray(p), data, grid)["q1"]
    assert 0.10 <= thr <= 0.40 and raw[grid.index(thr)] == raw[1]


def test_a_bench_without_a_nodes_questions_is_an_input_error(
    bench: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """No NQ5 records: the motion head has nothing to learn from — exit 2 naming it (was a
    scikit-learn traceback about an array with 0 samples)."""
    import shutil

    bad = tmp_path / "bench"
    shutil.copytree(bench, bad)
    manifest = json.loads((bad / "manifest.json").read_text())
    qpath = bad / manifest["questions"]
    records = json.loads(qpath.read_text())
    qpath.write_text(json.dumps([r for r in records if r.get("qa_type_id") != 15]))
    code = main(["train", "--bench", str(bad), "--method", "gmark", "--semantics", "official",
                 "--val-every", "2", "--workers", "1", "--out", str(tmp_path / "m")])
    assert code == 2
    err = capsys.readouterr().err
    assert "motion (NQ5): 0 rows to fit, 0 to choose thresholds" in err
    assert not (tmp_path / "m").exists()
