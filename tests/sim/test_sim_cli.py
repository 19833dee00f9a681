import json
import subprocess
import sys
from pathlib import Path

import pytest

from gmark_rdf.cli.main import main
from gmark_rdf.scene.adapters.real_kit import default_real_dir


@pytest.fixture(scope="module")
def kit(tmp_path_factory):
    out = tmp_path_factory.mktemp("kit")
    assert (
        main(
            [
                "sim",
                "--scenes",
                "3",
                "--frames",
                "36",
                "--seed",
                "3",
                "--out",
                str(out),
                "--workers",
                "1",
            ]
        )
        == 0
    )
    return out


def test_generate_and_stats(kit, capsys):
    manifest = json.loads((kit / "manifest.json").read_text())
    assert manifest["files"]["train"]["frames"] == 72 and manifest["files"]["val"]["frames"] == 36
    capsys.readouterr()
    assert main(["sim", "stats", str(kit / "train.jsonl.gz"), "--json"]) == 0
    stats = json.loads(capsys.readouterr().out)
    assert stats["train.jsonl.gz"]["frames"] == 72
    assert 0 < stats["train.jsonl.gz"]["objects_per_frame_mean"] < 100


def test_frame_to_scene_and_plot(kit, tmp_path, assert_valid_scene):
    out = tmp_path / "scene.json"
    assert (
        main(
            [
                "sim",
                "frame",
                str(kit),
                "--split",
                "train",
                "--scene",
                "0",
                "--frame",
                "3",
                "--profile",
                "realistic",
                "--history",
                "2",
                "-o",
                str(out),
            ]
        )
        == 0
    )
    scene = json.loads(out.read_text())
    assert_valid_scene(scene)
    assert len(scene["history"]) == 2
    png = tmp_path / "f.png"
    assert (
        main(
            [
                "sim",
                "plot",
                str(kit),
                "--split",
                "train",
                "--scene",
                "0",
                "--frame",
                "3",
                "-o",
                str(png),
            ]
        )
        == 0
    )
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_synth_command(tmp_path, assert_valid_scene):
    out = tmp_path / "s.json"
    assert main(["synth", "--agents", "3", "--seed", "4", "--history", "1", "-o", str(out)]) == 0
    scene = json.loads(out.read_text())
    assert_valid_scene(scene)
    assert len(scene["agents"]) == 3


def test_errors_map_to_exit_codes(tmp_path, capsys):
    assert main(["sim", "stats", str(tmp_path / "missing")]) == 2
    assert main(["sim"]) == 2
    assert main(["sim", "frame", str(tmp_path / "missing"), "--scene", "0", "--frame", "0"]) == 2


@pytest.mark.shared_data
def test_stats_against_real(kit, capsys):
    if not (default_real_dir() / "train.jsonl.gz").is_file():
        pytest.skip("real V2V4Real GT kit absent (set GMARK_V2V4REAL_DIR)")
    assert main(["sim", "stats", "real", str(kit / "train.jsonl.gz")]) == 0
    table = capsys.readouterr().out
    assert "| objects_per_frame_mean | 12.98 |" in table


def test_ap_command_writes_the_report(kit, tmp_path, capsys):
    out = tmp_path / "ap.json"
    args = ["sim", "ap", "--kit", str(kit / "val.jsonl.gz"), "--profile", "oracle"]
    assert main([*args, "--out", str(out)]) == 0
    report = json.loads(out.read_text())
    assert json.loads(capsys.readouterr().out) == report
    ego, late = report["ego_only"], report["late_fusion"]
    # exact boxes: every detection is a TP at both thresholds; late fusion reaches more boxes
    assert ego["ap50"] == ego["ap70"] and late["ap50"] == late["ap70"]
    assert 0 < ego["ap50"] < late["ap50"] <= 100
    assert report["frames"] == 36 and report["evaluation"]["gt_range_m"] == [-100, 100, -40, 40]
    assert main(["sim", "ap", "--kit", str(tmp_path / "missing.jsonl.gz")]) == 2
    assert main(["sim", "ap", "--kit", str(out)]) == 2  # JSON, but not a gzip kit


@pytest.mark.shared_data
def test_calibration_bench_prints_seeds_and_their_mean(tmp_path):
    if not (default_real_dir() / "train.jsonl.gz").is_file():
        pytest.skip("real V2V4Real GT kit absent (set GMARK_V2V4REAL_DIR)")
    script = Path(__file__).resolve().parents[2] / "bench" / "sim_calibration.py"
    out = subprocess.run(
        [
            sys.executable,
            str(script),
            "--seeds",
            "1",
            "2",
            "--scenes",
            "2",
            "--frames",
            "4",
            "--workers",
            "1",
            "--keep",
            str(tmp_path),
        ],
        check=True,
        capture_output=True,
        text=True,
        timeout=600,
    ).stdout
    assert "| figure | real | seed 1 | seed 2 | mean | mean diff | worst diff | |" in out
    assert "| objects_per_frame_mean | 12.98 |" in out and (tmp_path / "seed-2").is_dir()


def test_frame_without_poses_estimates_cav1_pose_and_says_so(kit, tmp_path, capsys,
                                                              assert_valid_scene):
    """A kit frame without poses (most of the real dev sample's) becomes a scene as the real
    train split's frames do (was an error pointing at a Python module)."""
    import gzip

    src = next(p for p in sorted(kit.glob("*.jsonl.gz")) if p.stat().st_size > 100)
    with gzip.open(src, "rt") as fh:
        records = [json.loads(line) for line in fh]
    first = records[0]
    first["poses"] = None
    bare = tmp_path / "bare.jsonl.gz"
    with gzip.open(bare, "wt") as fh:
        fh.writelines(json.dumps(r) + "\n" for r in records)
    out = tmp_path / "f.json"
    argv = ["sim", "frame", str(bare), "--scene", str(first["scene_index"]),
            "--frame", str(first["frame"]), "-o", str(out)]
    assert main(argv) == 0
    assert "has no CAV poses" in capsys.readouterr().err
    scene = json.loads(out.read_text())
    assert_valid_scene(scene)
    assert [a["agent_id"] for a in scene["agents"]] == ["ego", "cav1"]
    for vis in (None, {"ego": None, "cav1": [1]}):  # nothing to estimate CAV_1's pose from
        first["visible_to"] = vis
        with gzip.open(bare, "wt") as fh:
            fh.writelines(json.dumps(r) + "\n" for r in records)
        assert main(argv) == 2  # was an AttributeError / TypeError traceback
        assert "no per-CAV visibility" in json.loads(capsys.readouterr().err)["error"]


def test_sim_commands_refuse_a_wrong_kit_record_naming_file_and_line(kit, tmp_path, capsys):
    """`gmark sim frame|plot|stats` read kits with the same record check as `gmark bench`."""
    import gzip

    src = next(p for p in sorted(kit.glob("*.jsonl.gz")) if p.stat().st_size > 100)
    with gzip.open(src, "rt") as fh:
        records = [json.loads(line) for line in fh]
    records[2]["objects"][0]["l"] = -4.0  # was read as is
    bad = tmp_path / "bad.jsonl.gz"
    with gzip.open(bad, "wt") as fh:
        fh.writelines(json.dumps(r) + "\n" for r in records)
    r = records[2]
    for argv in (["sim", "frame", str(bad), "--scene", str(r["scene_index"]), "--frame", "0"],
                 ["sim", "stats", str(bad)]):
        assert main(argv) == 2
        err = json.loads(capsys.readouterr().err)
        assert f"{bad}:3 (scene {r['scene_index']}, frame {r['frame']})" in err["error"]
        assert err["problems"][0]["pointer"] == "/objects/0/l"
