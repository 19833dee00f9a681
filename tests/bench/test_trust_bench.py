"""``gmark bench trust`` end to end and ``bench.trust.run_trust_bench`` on a tiny simulated bench
(and, with the shared data, the real dev sample): the report's keys, the flags' recall and false
flags, the scores with and without trust, and refusals of bad input with exit code 2."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import pytest

from gmark_rdf.bench.attacks import ATTACKS, AttackConfig
from gmark_rdf.bench.run import bench_config, run_benchmark
from gmark_rdf.bench.trust import run_trust_bench
from gmark_rdf.cli.main import main

DEV_KIT = (Path(__file__).resolve().parents[3] / "shared" / "data" / "v2vgot_real_dev"
           / "test_dev.jsonl.gz")
NODES = {f"nq{n}" for n in range(1, 10)}
RULES = bench_config(heads="rules")


def _make(kit: Path, out: Path) -> Path:
    assert main(["bench", "make", "--kit", str(kit), "--profile", "realistic", "--seed", "0",
                 "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def bench(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """10 scenes of one simulated drive (ego + one partner)."""
    root = tmp_path_factory.mktemp("trust")
    assert main(["sim", "--scenes", "1", "--frames", "40", "--seed", "0", "--val-fraction", "0",
                 "--out", str(root / "kit")]) == 0
    return _make(root / "kit" / "train.jsonl.gz", root / "b")


def test_cli_ghost_report_flags_ghosts_and_trust_restores_the_scores(bench, tmp_path, capsys):
    out = tmp_path / "deep" / "trust.json"
    assert main(["bench", "trust", "--bench", str(bench), "--attack", "ghost",
                 "--out", str(out)]) == 0
    printed = json.loads(capsys.readouterr().out)
    r = json.loads(out.read_text())
    assert printed == {k: v for k, v in r.items() if k != "scores"}
    assert r["attack"] == "ghost" and r["heads"] == "rules" and r["n_scenes"] == 10
    assert r["attack_config"]["ghost_range_m"] == 25.0 and r["attack_config"]["n"] == 2
    # two ghosts per scene, each its own partner-only hypothesis in the ego's free space
    assert r["n_attacked_observations"] == r["n_attacked_hypotheses"] == 20
    assert r["n_free_space_ghosts"] == 20 and r["recall_free_space"] == r["recall"]
    # 19 of 20: one ghost, moved back at the velocity its liar gave it, meets an ego detection
    # of a history frame, and trust's seen-before rule trusts it (kg.trust)
    assert r["recall"] >= 0.9
    # 3 of 54 on this tiny bench (the ≤ 5 % target is met on the full benches: README)
    assert r["n_honest_partner_only"] > 0 and r["false_flag_rate"] <= 0.1
    assert r["false_flag_rate"] == round(r["n_false_flags"] / r["n_honest_partner_only"], 4)
    assert r["n_honest_hidden"] > 0 and r["false_flag_rate_hidden"] == 0.0

    s = r["scores"]
    for state in ("clean", "attacked"):
        for trust in ("with_trust", "without_trust"):
            assert set(s[state][trust]) == NODES
    # with trust is what `bench run` / `bench eval` report for the KG method's rule heads (the
    # default), without trust what they report with --no-trust
    assert s["clean"]["with_trust"] == run_benchmark(bench, "gmark", RULES).report.to_dict()
    assert s["clean"]["without_trust"] == run_benchmark(
        bench, "gmark", replace(RULES, trust=False)).report.to_dict()
    attacked = s["attacked"]
    assert attacked["without_trust"]["nq1"]["f1@0.5"] < attacked["with_trust"]["nq1"]["f1@0.5"]
    # the flagged ghosts leave the Q1-Q4 candidates: with trust no node scores below without it
    for node in ("nq1", "nq2", "nq3", "nq4"):
        assert attacked["with_trust"][node]["f1@0.5"] >= attacked["without_trust"][node]["f1@0.5"]


def test_bench_run_says_whether_trust_applied(bench, tmp_path, capsys):
    for flag, trust in (([], True), (["--no-trust"], False)):
        out = tmp_path / str(trust)
        assert main(["bench", "run", "--bench", str(bench), "--method", "gmark", "--heads",
                     "rules", "--out", str(out), *flag]) == 0
        run = json.loads((out / "results.json").read_text())["runs"][0]
        assert run["trust"] is trust
        assert run["label"].endswith("without trust") is not trust
        assert run["report"] == run_benchmark(
            bench, "gmark", replace(RULES, trust=trust)).report.to_dict()
    capsys.readouterr()


def test_an_n_beyond_the_room_in_the_scenes_is_said_and_counted(bench, tmp_path, capsys):
    """--n more ghosts than the ego's free space holds: each scene gets what fits, stderr says
    so, and trust.json counts what was placed (it was silently capped)."""
    out = tmp_path / "trust.json"
    assert main(["bench", "trust", "--bench", str(bench), "--attack", "ghost", "--n", "500",
                 "--out", str(out)]) == 0
    err = capsys.readouterr().err
    r = json.loads(out.read_text())
    assert r["n_requested_per_scene"] == 500 and r["n_scenes_short"] == r["n_scenes"] == 10
    assert 20 < r["n_attacked_observations"] < 5000
    assert (f"warning: --n 500 per scene was more than 10 of 10 scenes had free space for a "
            f"ghost (see --ghost-range-m): {r['n_attacked_observations']} placed in all, not "
            "5000") in err
    assert main(["bench", "trust", "--bench", str(bench), "--attack", "pose", "--out",
                 str(out)]) == 0
    assert "warning" not in capsys.readouterr().err
    r = json.loads(out.read_text())
    assert r["n_requested_per_scene"] is None and r["n_scenes_short"] == 0


def test_every_attack_on_the_tiny_bench(bench):
    reports = {a: run_trust_bench(bench, a, RULES, scores=False) for a in ATTACKS}
    for a, r in reports.items():
        assert "scores" not in r and r["attack"] == a and r["n_attacked_observations"] > 0
        # honest partner-only hypotheses are those of the clean scenes: the same for every attack
        assert r["false_flag_rate"] == reports["ghost"]["false_flag_rate"]
    assert reports["remove"]["recall"] is None and reports["remove"]["n_attacked_hypotheses"] == 0
    assert reports["remove"]["n_attacked_observations"] == 20  # 2 real boxes per scene
    for a in ("shift", "pose"):
        assert reports[a]["n_attacked_hypotheses"] > 0 and 0.0 <= reports[a]["recall"] <= 1.0
        assert "recall_free_space" not in reports[a]
    # the liar's every observation is attacked under pose: more than the 2 shifted ones a scene
    assert reports["pose"]["n_attacked_observations"] > reports["shift"]["n_attacked_observations"]


def test_reports_are_seeded(bench):
    a = run_trust_bench(bench, "ghost", RULES, seed=1, scores=False)
    assert a == run_trust_bench(bench, "ghost", RULES, seed=1, scores=False)
    whole = run_trust_bench(bench, "ghost", RULES, seed=1, scores=False,
                            attack_cfg=AttackConfig(ghost_range_m=None))
    assert whole["attack_config"]["ghost_range_m"] is None
    anywhere = run_trust_bench(bench, "ghost", RULES, scores=False,
                               attack_cfg=AttackConfig(where="any"))
    assert "recall_free_space" not in anywhere and anywhere["recall"] is not None


def _bad(args: list[str], capsys: pytest.CaptureFixture[str]) -> dict:
    capsys.readouterr()
    assert main(["bench", "trust", *args]) == 2
    err: dict = json.loads(capsys.readouterr().err)
    return err


def _copy(bench: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(bench, tmp_path / "copy"))


@pytest.mark.parametrize(
    ("option", "value"),
    [("--n", "0"), ("--ghost-range-m", "-5"), ("--ghost-range-m", "nan"),
     ("--ghost-range-m", "inf"), ("--seed", "-5")],
)
def test_bad_options_exit_2_naming_the_option(option, value, bench, tmp_path, capsys):
    out = tmp_path / "t.json"
    err = _bad(["--bench", str(bench), "--attack", "ghost", option, value, "--out", str(out)],
               capsys)
    assert err["problems"][0]["pointer"] == option and option in err["error"]
    assert not out.exists()


def test_a_models_folder_without_a_model_file_exits_2(bench, tmp_path, capsys):
    err = _bad(["--bench", str(bench), "--attack", "ghost", "--models", str(tmp_path),
                "--out", str(tmp_path / "t.json")], capsys)
    assert err["problems"][0]["pointer"] == "--models" and "gmark-official.json" in err["error"]


def test_an_unknown_attack_is_refused_by_the_parser(bench, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["bench", "trust", "--bench", str(bench), "--attack", "teleport",
              "--out", str(tmp_path / "t.json")])
    assert exc.value.code == 2 and "ghost" in capsys.readouterr().err


def test_bad_bench_folders_exit_2(bench, tmp_path, capsys):
    out = str(tmp_path / "t.json")
    err = _bad(["--bench", str(tmp_path / "none"), "--attack", "ghost", "--out", out], capsys)
    assert "manifest.json not found" in err["error"] and "gmark bench make" in err["error"]

    b = _copy(bench, tmp_path)
    manifest = json.loads((b / "manifest.json").read_text())
    first = b / manifest["scenes"][0]["file"]
    raw = json.loads(first.read_text())
    raw["agents"] = [a for a in raw["agents"] if a["role"] == "ego"]
    first.write_text(json.dumps(raw))
    err = _bad(["--bench", str(b), "--attack", "shift", "--out", out], capsys)
    assert "has no partner" in err["error"] and raw["scene_id"] in err["error"]

    first.write_text("{not json")
    err = _bad(["--bench", str(b), "--attack", "ghost", "--out", out], capsys)
    assert "is not JSON" in err["error"] and first.name in err["error"]

    first.unlink()
    err = _bad(["--bench", str(b), "--attack", "ghost", "--out", out], capsys)
    assert "cannot read the bench scene" in err["error"] and first.name in err["error"]

    (b / "manifest.json").write_text(json.dumps({"version": "bench-2"}))
    err = _bad(["--bench", str(b), "--attack", "ghost", "--out", out], capsys)
    assert "not a bench manifest" in err["error"]
    (b / "manifest.json").write_text("[")
    err = _bad(["--bench", str(b), "--attack", "ghost", "--out", out], capsys)
    assert "is not JSON" in err["error"]
    assert not Path(out).exists()


@pytest.mark.shared_data
def test_ghosts_are_flagged_on_the_real_dev_sample(tmp_path):
    """The issue's target on the real kit: ≥ 90 % recall at ≤ 5 % false flags."""
    if not DEV_KIT.is_file():
        pytest.skip(f"real V2V-GoT-QA development sample absent at {DEV_KIT} (../shared/data)")
    r = run_trust_bench(_make(DEV_KIT, tmp_path / "dev"), "ghost", RULES, scores=False)
    assert r["n_free_space_ghosts"] >= 40
    assert r["recall_free_space"] >= 0.9 and r["false_flag_rate"] <= 0.05
    assert r["false_flag_rate_hidden"] == 0.0


#: every bench command that reads a bench folder, with what it needs besides --bench and --out
READERS = {"run": ["--method", "gmark", "--heads", "rules"], "comm": ["--heads", "rules"],
           "trust": ["--attack", "ghost"]}


def _refused(command: str, bench: Path, out: Path, capsys: pytest.CaptureFixture[str],
             *extra: str) -> str:
    capsys.readouterr()
    code = main(["bench", command, "--bench", str(bench), *READERS[command], *extra,
                 "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2, err
    return err


@pytest.mark.parametrize("command", sorted(READERS))
def test_every_bench_reader_refuses_a_broken_folder_with_exit_2(command, bench, tmp_path,
                                                                capsys):
    """No traceback for a folder without its questions, with a scene that is not JSON or is
    gone, and nothing written."""
    out = tmp_path / ("r" if command == "run" else "r.json")
    b = _copy(bench, tmp_path)
    manifest = json.loads((b / "manifest.json").read_text())
    (b / manifest["questions"]).rename(b / "elsewhere.json")
    assert "names the questions file" in _refused(command, b, out, capsys)
    (b / "elsewhere.json").rename(b / manifest["questions"])
    first = b / manifest["scenes"][0]["file"]
    first.write_text("{")
    assert "is not JSON" in _refused(command, b, out, capsys)
    first.unlink()
    assert "cannot read the bench scene" in _refused(command, b, out, capsys)
    assert not out.exists()


@pytest.mark.parametrize("command", sorted(READERS))
def test_an_out_of_the_wrong_kind_is_refused_before_any_work(command, bench, tmp_path, capsys):
    if command == "run":  # a folder of results: an existing file is not one
        (tmp_path / "f").write_text("x")
        assert "is a file" in _refused(command, bench, tmp_path / "f", capsys)
    else:  # a file: a folder is not one
        assert "is a folder" in _refused(command, bench, tmp_path, capsys)


@pytest.mark.parametrize("command", ["run", "comm"])
def test_a_models_folder_without_the_files_is_an_input_error(command, bench, tmp_path, capsys):
    """Exit 2 naming the file, before any method is answered (bench run used to answer the
    first method, then fail with exit 1 on the second's missing file)."""
    only = tmp_path / "only"
    only.mkdir()
    capsys.readouterr()
    args = ["bench", command, "--bench", str(bench), "--models", str(only),
            "--out", str(tmp_path / ("r" if command == "run" else "r.json"))]
    if command == "run":
        args[4:4] = ["--method", "gmark", "late-fusion"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "gmark-official.json" in err and "--heads rules" in err
    assert not (tmp_path / "r").exists() and not (tmp_path / "r.json").exists()


@pytest.mark.parametrize("command", sorted(READERS))
def test_every_bench_command_names_the_model_files_that_answered(command, bench, tmp_path,
                                                                 capsys):
    """results.json (run), comm.json and trust.json say which model files answered, with their
    sha256 — and that none did for the rule heads (comm and trust did not say)."""
    import hashlib

    from gmark_rdf.heads.learned.model_file import default_model_path

    shipped = default_model_path("gmark", "official")

    def written(*extra: str) -> list[dict[str, str]]:
        out = tmp_path / f"{command}-{len(extra)}" / ("" if command == "run" else "out.json")
        assert main(["bench", command, "--bench", str(bench), *extra, "--out", str(out)]) == 0
        capsys.readouterr()
        return json.loads((out / "results.json" if command == "run" else out).read_text())[
            "model_files"]

    base = ["--method", "gmark"] if command == "run" else []
    if command == "trust":
        base = ["--attack", "ghost"]
    learned = ["--models", str(shipped.parent)]
    assert written(*base, *learned) == [{
        "method": "gmark", "semantics": "official", "path": str(shipped),
        "sha256": hashlib.sha256(shipped.read_bytes()).hexdigest()}]
    rules = [] if command == "trust" else ["--heads", "rules"]
    assert written(*base, *rules) == []
