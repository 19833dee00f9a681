"""``gmark bench`` round trips through gmark_rdf.cli.main.main."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest
from bench_kits import moving_kit, scenario_kit, write_kit

from gmark_rdf.cli import main as cli


@pytest.fixture(autouse=True)
def _only_importable_command_groups(monkeypatch: pytest.MonkeyPatch) -> None:
    assert "gmark_rdf.cli.bench" in cli.COMMAND_MODULES
    present = tuple(m for m in cli.COMMAND_MODULES if importlib.util.find_spec(m) is not None)
    monkeypatch.setattr(cli, "COMMAND_MODULES", present)


def test_questions_then_eval(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    kit = write_kit(
        scenario_kit() + moving_kit(35, first_scene=2, first_global=37), tmp_path / "kit.jsonl.gz"
    )
    q = tmp_path / "q.json"
    assert cli.main(["bench", "questions", "--kit", str(kit), "--out", str(q)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["n_records"] == len(json.loads(q.read_text())) == 9 * 2 * 6
    assert summary["per_node"]["nq9"] == 12 and summary["rules"] == "official"

    # reference answers written as another system would: only id, qa_type_id, outputs
    a = tmp_path / "a.jsonl"
    recs = json.loads(q.read_text())
    a.write_text(
        "".join(
            json.dumps(
                {
                    "id": r["id"],
                    "qa_type_id": r["qa_type_id"],
                    "outputs": r["conversations"][1]["value"],
                }
            )
            + "\n"
            for r in recs
            if r["qa_type_id"] != 12
        )
    )  # NQ2 answers missing
    report = tmp_path / "r.json"
    assert (
        cli.main(
            ["bench", "eval", "--questions", str(q), "--answers", str(a), "--out", str(report)]
        )
        == 0
    )
    captured = capsys.readouterr()
    table = captured.out
    assert "NQ1  n=12" in table and "collision_rate=" in table
    rep = json.loads(report.read_text())
    assert rep["nq1"]["f1@0.5"] == 1.0 and rep["nq9"]["l2_avg"] == 0.0
    assert rep["nq2"]["n_missing_answers"] == 12 and rep["nq2"]["recall@4"] == 0.0
    assert "12 of 108 question(s) have no answer" in captured.err
    nested = tmp_path / "new" / "folder" / "r.json"  # --out makes its folder
    assert cli.main(["bench", "eval", "--questions", str(q), "--answers", str(a),
                     "--out", str(nested)]) == 0
    assert json.loads(nested.read_text())["nq1"]["f1@0.5"] == 1.0


def test_eval_with_kit_supplies_collision_boxes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    frames = moving_kit(32)
    kit = write_kit(frames, tmp_path / "kit.jsonl.gz")
    q = tmp_path / "q.json"
    assert (
        cli.main(["bench", "questions", "--kit", str(kit), "--rules", "corrected", "--out", str(q)])
        == 0
    )
    recs = json.loads(q.read_text())
    for r in recs:
        r.pop("gmark_future_gt_boxes_bev", None)
    q.write_text(json.dumps(recs))
    a = tmp_path / "a.jsonl"
    a.write_text(
        "".join(json.dumps(dict(r, outputs=r["conversations"][1]["value"])) + "\n" for r in recs)
    )
    out = tmp_path / "r.json"
    assert (
        cli.main(["bench", "eval", "--questions", str(q), "--answers", str(a), "--out", str(out)])
        == 0
    )
    assert "collision_rate" not in json.loads(out.read_text())["nq9"]
    assert (
        cli.main(
            [
                "bench",
                "eval",
                "--questions",
                str(q),
                "--answers",
                str(a),
                "--out",
                str(out),
                "--kit",
                str(kit),
            ]
        )
        == 0
    )
    assert json.loads(out.read_text())["nq9"]["n_collision_samples"] == 4
    capsys.readouterr()


def test_bad_input_exit_code(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "q.json").write_text(json.dumps([{"id": 0}]))
    (tmp_path / "a.jsonl").write_text("")
    code = cli.main(
        [
            "bench",
            "eval",
            "--questions",
            str(tmp_path / "q.json"),
            "--answers",
            str(tmp_path / "a.jsonl"),
        ]
    )
    assert code == cli.EXIT_INPUT
    err = json.loads(capsys.readouterr().err)
    assert "/0/conversations" in {p["pointer"] for p in err["problems"]}


def test_assets_export_import(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    kit = write_kit(scenario_kit(), tmp_path / "kit.jsonl.gz")
    assert (
        cli.main(["bench", "assets-export", "--kit", str(kit), "--out", str(tmp_path / "npy")]) == 0
    )
    out = tmp_path / "back.jsonl.gz"
    scenes = tmp_path / "scenes"
    assert (
        cli.main(
            [
                "bench",
                "assets-import",
                "--assets",
                str(tmp_path / "npy"),
                "--out",
                str(out),
                "--scenes-dir",
                str(scenes),
            ]
        )
        == 0
    )
    assert len(list(scenes.glob("*.json"))) == 37
    scene = json.loads((scenes / "v2vgot-00-0000.json").read_text())
    assert scene["agents"][1]["pose"]["x_m"] == pytest.approx(25.0, abs=1e-4)
    assert json.loads(capsys.readouterr().out.splitlines()[-1])["n_frames"] == 37
    assert (
        cli.main(["bench", "questions", "--kit", str(out), "--out", str(tmp_path / "q.json")]) == 0
    )


def test_questions_without_a_usable_frame_exit_2_like_make(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    frames = [dict(f, poses=None) for f in moving_kit(40)]
    kit = write_kit(frames, tmp_path / "k.jsonl.gz")
    out = tmp_path / "q.json"
    assert cli.main(["bench", "questions", "--kit", str(kit), "--out", str(out)]) == cli.EXIT_INPUT
    assert "no frame of its 40 can become a benchmark frame (40 no_pose" in capsys.readouterr().err
    assert not out.exists()
