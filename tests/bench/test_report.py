"""``gmark report`` on tiny benches: its numbers are run_benchmark's, plan-copy is scored like
any answerer, labels name the inputs, the figures are valid and byte-stable PNGs."""

from __future__ import annotations

import gzip
import json
import math
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from gmark_rdf.bench import report as report_module
from gmark_rdf.bench.baselines import ABLATIONS, METHODS
from gmark_rdf.bench.figures import save_grouped_bars
from gmark_rdf.bench.latency import STAGES
from gmark_rdf.bench.plan_copy import answer_plan_copy, run_plan_copy
from gmark_rdf.bench.records import load_questions, save_questions
from gmark_rdf.bench.report import EXTRA_COLUMNS
from gmark_rdf.bench.run import (
    COLUMNS,
    PUBLISHED,
    bench_config,
    compute_table_values,
    format_cell,
    run_benchmark,
)
from gmark_rdf.cli.main import main
from gmark_rdf.heads.learned.model_file import load_models
from gmark_rdf.heads.retrieval import RetrievalConfig
from gmark_rdf.qa import text as T

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
DEV_KIT = Path(__file__).resolve().parents[3] / "shared" / "data" / "v2vgot_real_dev" / (
    "test_dev.jsonl.gz")


def _make(kit: Path, out: Path, profile: str = "realistic") -> Path:
    assert main(["bench", "make", "--kit", str(kit), "--profile", profile, "--seed", "0",
                 "--history", "3", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def kit(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("kit")
    assert main(["sim", "--scenes", "2", "--frames", "40", "--seed", "3", "--val-fraction", "0",
                 "--out", str(out)]) == 0
    return out / "train.jsonl.gz"


@pytest.fixture(scope="module")
def bench(kit: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _make(kit, tmp_path_factory.mktemp("bench") / "b")


@pytest.fixture(scope="module")
def rules_report(bench: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("report-rules")
    assert main(["report", "--bench", str(bench), "--out", str(out), "--heads", "rules",
                 "--latency-scenes", "4"]) == 0
    return out


@pytest.fixture(scope="module")
def models(bench: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("models")
    assert main(["train", "--bench", str(bench), "--method", "gmark", "late-fusion",
                 "--semantics", "official", "--val-every", "2", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def learned_report(bench: Path, models: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("report-learned")
    assert main(["report", "--bench", str(bench), "--out", str(out), "--models", str(models),
                 "--methods", "gmark", "late-fusion", "--ablations", "no-provenance",
                 "--latency-scenes", "3"]) == 0
    return out


def _doc(folder: Path) -> dict:
    return json.loads((folder / "report.json").read_text())


def _row(doc: dict, kind: str, method: str, ablation: str | None = None,
         semantics: str | None = "official") -> dict:
    (row,) = [r for r in doc["rows"] if r["kind"] == kind and r["method"] == method
              and r["ablation"] == ablation and r["semantics"] == semantics]
    return row


def _assert_row_is(row: dict, run, md: str, label: str | None = None) -> None:
    """The row's numbers are ``run``'s, in report.json and on the page (under ``label``)."""
    assert row["report"] == run.report.to_dict()
    assert tuple(row["table"].values()) == compute_table_values(run.report)
    assert tuple(row["extra"].values()) == compute_table_values(run.report, EXTRA_COLUMNS)
    cells = " | ".join(format_cell(v, c) for v, (c, _, _) in
                       zip(compute_table_values(run.report), COLUMNS, strict=True))
    assert f"| {label or row['label']} | {cells} |" in md


# --- the numbers are run_benchmark's -----------------------------------------------------------


def test_rule_report_numbers_equal_run_benchmark(bench: Path, rules_report: Path) -> None:
    doc, md = _doc(rules_report), (rules_report / "report.md").read_text()
    assert doc["configuration"]["heads"] == "rules"
    assert {r["method"] for r in doc["rows"] if r["kind"] == "method"} == set(METHODS)
    assert {r["ablation"] for r in doc["rows"] if r["kind"] == "ablation"} == set(ABLATIONS)
    for method in METHODS:
        _assert_row_is(_row(doc, "method", method), run_benchmark(bench, method), md)
    run = run_benchmark(bench, "gmark", ablation="no-candidates")
    _assert_row_is(_row(doc, "ablation", "gmark", "no-candidates"), run, md,
                   "ablation `no-candidates`")
    # the rules read no ψ features: a feature ablation is the KG method's row, as the page says
    assert _row(doc, "ablation", "gmark", "no-provenance")["report"] == (
        _row(doc, "method", "gmark")["report"])
    assert "change nothing" in md
    for label, _ in PUBLISHED:
        assert label in md


def test_learned_report_numbers_equal_run_benchmark(
    bench: Path, models: Path, learned_report: Path
) -> None:
    doc, md = _doc(learned_report), (learned_report / "report.md").read_text()
    assert doc["configuration"]["heads"] == "learned"
    files = {f["method"]: f for f in doc["configuration"]["model_files"]}
    assert set(files) == {"gmark", "late-fusion"} and len(files["gmark"]["sha256"]) == 64
    for method in ("gmark", "late-fusion"):
        cfg = bench_config(heads="learned", models=load_models(models / f"{method}-official.json"))
        _assert_row_is(_row(doc, "method", method), run_benchmark(bench, method, cfg), md)
        if method == "gmark":
            run = run_benchmark(bench, method, cfg, ablation="no-provenance")
            _assert_row_is(_row(doc, "ablation", "gmark", "no-provenance"), run, md,
                           "ablation `no-provenance`")
    assert "learned heads, official answer semantics" in _row(doc, "method", "gmark")["label"]
    assert doc["benches"][0]["latency"]["heads"] == "learned"


# --- plan-copy --------------------------------------------------------------------------------


def test_plan_copy_row_is_the_stated_plan_scored_by_the_evaluator(
    bench: Path, rules_report: Path
) -> None:
    doc, md = _doc(rules_report), (rules_report / "report.md").read_text()
    row = _row(doc, "plan-copy", "plan-copy", semantics=None)
    run = run_plan_copy(bench)
    _assert_row_is(row, run, md)
    assert set(row["report"]) == {"nq8", "nq9"}  # it answers nothing else: "–" in the table
    assert [c for c, v in row["table"].items() if v is None] == [c for c, n, _ in COLUMNS
                                                                 if n not in (8, 9)]
    # on simulated kits the NQ9 reference is the asker's future, which its questions state
    nq9 = row["report"]["nq9"]
    assert nq9["l2_1s"] == nq9["l2_2s"] == nq9["l2_3s"] == nq9["l2_avg"] == 0.0
    refs = {r.key: r.answer for r in load_questions(bench / "questions.json")}
    assert all(out == refs[r.key] for r, out in zip(run.records, run.outputs, strict=True)
               if r.node == 9)
    assert row["report"]["nq8"]["n_samples"] == nq9["n_samples"] > 0


def test_plan_copy_reads_no_reference_field(bench: Path, tmp_path: Path) -> None:
    copy = tmp_path / "b"
    shutil.copytree(bench, copy)
    questions = load_questions(bench / "questions.json")
    scrambled = [replace(q, answer="The suggested future trajectory is [(9.0,9.0)].",
                         future_trajectory_str_in_ego="[(1.0,1.0)]",
                         future_trajectory_str_in_self="[(1.0,1.0)]",
                         suggested_speed_idx=0 if q.suggested_speed_idx is not None else None,
                         dist=0.0 if q.dist is not None else None) for q in questions]
    save_questions(scrambled, copy / "questions.json")
    clean, other = run_plan_copy(bench), run_plan_copy(copy)
    assert clean.outputs == other.outputs
    assert clean.report.to_dict()["nq9"]["l2_avg"] != other.report.to_dict()["nq9"]["l2_avg"]


def test_plan_copy_classifies_the_plan_in_the_askers_own_frame() -> None:
    plan = "[(10.0,1.0),(10.0,2.0),(10.0,3.0),(10.0,4.0),(10.0,5.0),(10.0,6.0)]"
    q8 = ("I am CAV_1 at (10.0,0.0). What are the suggested speed and steering settings to avoid "
          "collision with nearby objects? Context: Where might those notable objects move in the "
          f"future if my planned future trajectory is {plan}? ")
    q9 = ("I am CAV_1 at (10.0,0.0). What is the suggested future trajectory to avoid collision "
          "with nearby objects?")
    # 1 m per 0.5 s along +y: very slow (0.1 < 1 <= 2 m); heading +y, so straight ahead …
    heading_y = answer_plan_copy({8: q8, 9: q9}, math.pi / 2)
    assert heading_y[8][1] == T.answer_nq8(T.SPEED_CLASSES.index("very slow"),
                                           T.STEERING_CLASSES.index("straight"))
    assert heading_y[9][1] == f"The suggested future trajectory is {plan}."
    assert heading_y[9][0].endswith(heading_y[8][1] + " ")  # NQ9's context: its own NQ8 answer
    # … heading +x, the same plan turns right (angle +90°, y > 0 is right)
    heading_x = answer_plan_copy({8: q8, 9: q9}, 0.0)
    assert heading_x[8][1] == T.answer_nq8(T.SPEED_CLASSES.index("very slow"),
                                           T.STEERING_CLASSES.index("right"))
    # a dialogue without a stated plan answers with the plan the scene shares
    bare = q8.split("Context:")[0]
    shared = np.array([[10.0 + k, 0.0] for k in range(1, 8)])
    out = answer_plan_copy({8: bare, 9: q9}, 0.0, shared)
    assert out[9][1] == T.answer_nq9(shared[:6].tolist())


# --- labels --------------------------------------------------------------------------------------


def test_labels_say_simulated_realistic_official_and_the_heads(
    rules_report: Path, learned_report: Path
) -> None:
    for folder, heads in ((rules_report, "rule heads"), (learned_report, "learned heads")):
        doc = _doc(folder)
        assert doc["benches"][0]["kit_source"]["kind"] == "simulated"
        for r in doc["rows"]:
            assert "— simulated realistic detections, official rules, seed 0" in r["label"]
            assert "real V2V4Real" not in r["label"] and "oracle" not in r["label"]
            if r["kind"] != "plan-copy":
                assert f"{heads}, official answer semantics" in r["label"]


def _real_looking_kit(sim_kit: Path, out: Path) -> Path:
    """The simulated frames declared the way the V2V4Real converter declares real ones."""
    with gzip.open(sim_kit, "rt") as f:
        frames = [json.loads(line) for line in f]
    frames = [f for f in frames if f["scene_index"] == 0]
    for f in frames:
        f.update(v="1.0.0", split="test", visibility_method="cmp_per_cav_kitti_labels")
        f.pop("layout", None)
    path = out / "real.jsonl.gz"
    with gzip.open(path, "wt") as fh:
        fh.writelines(json.dumps(f) + "\n" for f in frames)
    return path


def test_a_real_oracle_kit_and_corrected_semantics_are_labelled_so(
    kit: Path, tmp_path: Path
) -> None:
    bench = _make(_real_looking_kit(kit, tmp_path), tmp_path / "b", profile="oracle")
    out = tmp_path / "report"
    assert main(["report", "--bench", str(bench), "--out", str(out), "--heads", "rules",
                 "--methods", "gmark", "--ablations", "none", "--semantics", "official",
                 "corrected", "--latency-scenes", "0"]) == 0
    doc, md = _doc(out), (out / "report.md").read_text()
    assert doc["benches"][0]["kit_source"]["kind"] == "real"
    inputs = "— real V2V4Real test frames, oracle detections, official rules, seed 0"
    for sem in ("official", "corrected"):
        row = _row(doc, "method", "gmark", semantics=sem)
        assert row["label"] == f"gmark-rdf (KG) {inputs}, rule heads, {sem} answer semantics"
        cfg = bench_config(retrieval=RetrievalConfig(semantics=sem))
        _assert_row_is(row, run_benchmark(bench, "gmark", cfg), md)
    assert _row(doc, "method", "gmark", semantics="corrected")["report"] != (
        _row(doc, "method", "gmark")["report"])
    assert _row(doc, "plan-copy", "plan-copy", semantics=None)["label"].endswith(inputs[1:])
    assert "Not measured" in md and doc["benches"][0]["latency"] is None


@pytest.mark.shared_data
def test_plan_copy_on_the_real_development_sample(tmp_path: Path) -> None:
    if not DEV_KIT.is_file():
        pytest.skip(f"real V2V-GoT-QA development sample absent at {DEV_KIT} (../shared/data)")
    bench = _make(DEV_KIT, tmp_path / "b")
    run = run_plan_copy(bench)
    d = run.report.to_dict()
    # the released NQ9 answers are the asker's future too: copying the stated plan is exact
    assert d["nq9"]["n_samples"] == 46 and d["nq9"]["l2_avg"] == 0.0
    # NQ8 (own frame, from the scene's heading): one steering class of 46 differs
    assert d["nq8"]["speed_accuracy"] == 1.0 and d["nq8"]["accuracy"] == pytest.approx(45 / 46)


# --- figures, latency, refusals ------------------------------------------------------------------


def test_figures_are_valid_pngs_listed_in_the_report(rules_report: Path) -> None:
    doc, md = _doc(rules_report), (rules_report / "report.md").read_text()
    names = {f["file"] for f in doc["figures"]}
    assert names == {"b1-official-methods-scores.png", "b1-official-methods-l2.png",
                     "b1-official-ablations-scores.png", "b1-official-ablations-l2.png",
                     "b1-latency.png"}
    assert names == {p.name for p in rules_report.glob("*.png")}
    for name in names:
        data = (rules_report / name).read_bytes()
        assert data.startswith(PNG_SIGNATURE) and b"tIME" not in data
        with Image.open(rules_report / name) as img:
            img.verify()
        with Image.open(rules_report / name) as img:
            assert img.size == (1100, 480) and "Software" not in img.info
        assert f"]({name})" in md
    assert "bytes per sample is not drawn" in md and doc["bytes_per_sample"] is None


def test_the_same_numbers_give_the_same_png_bytes(tmp_path: Path) -> None:
    args = dict(title="t", groups=["NQ1 F1", "NQ2 F1"], ylabel="F1",
                series=[("gmark", [0.5, None]), ("flat", [0.0, 0.25])])
    a = save_grouped_bars(tmp_path / "a.png", **args)  # type: ignore[arg-type]
    b = save_grouped_bars(tmp_path / "b.png", **args)  # type: ignore[arg-type]
    assert a.read_bytes() == b.read_bytes()
    c = save_grouped_bars(tmp_path / "c.png", **{**args, "series": [("gmark", [0.6, None])]})  # type: ignore[arg-type]
    assert c.read_bytes() != a.read_bytes()


def test_latency_covers_every_stage_of_the_benchs_scenes(rules_report: Path) -> None:
    lat = _doc(rules_report)["benches"][0]["latency"]
    assert lat["n_scenes"] == 4 and lat["n_scenes_in_bench"] == 20 and lat["n_dialogues"] == 8
    assert list(lat["stages"]) == [k for k, _ in STAGES]
    assert all(s["median_ms"] > 0 and s["p90_ms"] >= s["median_ms"]
               for s in lat["stages"].values())
    assert len(lat["load_average_before"]) == 3 and lat["cpu_count"] >= 1
    assert "load average" in (rules_report / "report.md").read_text()


def test_without_models_the_report_says_what_to_pass(
    bench: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(report_module, "default_model_path",
                        lambda m, s: tmp_path / "none" / f"{m}-{s}.json")
    assert main(["report", "--bench", str(bench), "--out", str(tmp_path / "r")]) == 2
    err = json.loads(capsys.readouterr().err)["error"]
    assert "gmark-official" in err and "--heads rules" in err and "--models DIR" in err
    assert not (tmp_path / "r").exists()


def test_found_models_are_the_default(
    bench: Path, models: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(report_module, "default_model_path", lambda m, s: models / f"{m}-{s}.json")
    out = tmp_path / "r"
    assert main(["report", "--bench", str(bench), "--out", str(out), "--methods", "late-fusion",
                 "--ablations", "none", "--latency-scenes", "1"]) == 0
    doc = _doc(out)
    assert doc["configuration"]["heads"] == "learned"
    # the KG method's latency needs its models too
    assert {f["method"] for f in doc["configuration"]["model_files"]} == {"gmark", "late-fusion"}


@pytest.mark.parametrize("extra", [
    ["--heads", "rules", "--models", "models"],
    ["--heads", "learned", "--models", "no-such-folder"],
    ["--heads", "rules", "--ablations", "all", "no-candidates"],
    ["--heads", "rules", "--latency-scenes", "-1"],
], ids=["rules-with-models", "missing-model-files", "mixed-ablations", "negative-latency"])
def test_bad_options_exit_2(bench: Path, tmp_path: Path, extra: list[str]) -> None:
    assert main(["report", "--bench", str(bench), "--out", str(tmp_path / "r"), *extra]) == 2


def test_a_folder_that_is_no_bench_exits_2(tmp_path: Path) -> None:
    assert main(["report", "--bench", str(tmp_path), "--out", str(tmp_path / "r"),
                 "--heads", "rules"]) == 2
