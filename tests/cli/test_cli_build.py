"""``gmark build`` on many scenes (files, folders, JSON Lines, workers) and its ``--engine``."""

from __future__ import annotations

import gzip
import json

import pytest

from gmark_rdf.cli.main import main
from gmark_rdf.rdf.journal import open_store_folder
from tests.conftest import random_scene


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def scene(seed, scene_id=None):
    raw = random_scene(seed)
    raw["scene_id"] = scene_id or f"s{seed}"
    return raw


def stored(path):
    store = open_store_folder(path, read_only=True)
    try:
        return {sid: store.triple_count(sid) for sid in store.scene_ids()}
    finally:
        store.close()


@pytest.fixture
def mixed(tmp_path):
    """A folder of 2 good scene files, 1 bad one and a JSON Lines file with good, blank and
    bad lines (2 good, 2 bad)."""
    folder = tmp_path / "in"
    folder.mkdir()
    for k in (1, 2):
        (folder / f"a{k}.json").write_text(json.dumps(scene(k)))
    bad = scene(3)
    bad["agents"][0]["observations"][0]["x_m"] = "ten"
    (folder / "b.json").write_text(json.dumps(bad))
    lines = [json.dumps(scene(4)), "", "{not json", json.dumps(scene(5)),
             json.dumps({**scene(6), "agents": []})]
    (folder / "c.jsonl").write_text("\n".join(lines) + "\n")
    (folder / "notes.txt").write_text("not a scene, not read")
    return folder


def test_a_folder_with_bad_scenes_stores_the_good_ones_and_exits_2(tmp_path, capsys, mixed):
    code, out, err = run(capsys, "build", str(mixed), "--store", str(tmp_path / "db"))
    assert code == 2
    summary = json.loads(out)
    assert (summary["scenes"], summary["ok"], summary["failed"], summary["stored"]) == (7, 4, 3, 4)
    assert set(stored(tmp_path / "db")) == {"s1", "s2", "s4", "s5"}
    assert summary["triples"] == sum(stored(tmp_path / "db").values())
    by_where = {(f["file"].rsplit("/", 1)[-1], f.get("line")): f for f in summary["failures"]}
    assert set(by_where) == {("b.json", None), ("c.jsonl", 3), ("c.jsonl", 5)}
    assert by_where[("b.json", None)]["kind"] == "input"
    assert any(p["pointer"].endswith("/x_m") for p in by_where[("b.json", None)]["problems"])
    assert "not valid JSON" in by_where[("c.jsonl", 3)]["error"]
    assert any("/agents" in p["pointer"] for p in by_where[("c.jsonl", 5)]["problems"])
    assert "c.jsonl:3" in err and "b.json" in err  # each one on stderr as it is met


def test_workers_store_the_same_graphs_in_the_same_order(tmp_path, capsys, mixed):
    code, out, _ = run(capsys, "build", str(mixed), "--store", str(tmp_path / "inline"))
    inline = json.loads(out)
    code2, out2, _ = run(capsys, "build", str(mixed), "--store", str(tmp_path / "pool"),
                         "--workers", "2")
    pooled = json.loads(out2)
    assert code == code2 == 2
    assert stored(tmp_path / "pool") == stored(tmp_path / "inline")
    assert pooled["workers"] == 2
    for key in ("scenes", "ok", "failed", "stored", "triples", "failures"):
        assert pooled[key] == inline[key]


def test_many_files_and_gzipped_json_lines(tmp_path, capsys):
    one, two = tmp_path / "one.json", tmp_path / "two.json"
    one.write_text(json.dumps(scene(1)))
    two.write_text(json.dumps(scene(2)))
    with gzip.open(tmp_path / "more.jsonl.gz", "wt") as fh:
        fh.write(json.dumps(scene(3)) + "\n" + json.dumps(scene(1, "s1")) + "\n")  # s1 again
    code, out, _ = run(capsys, "build", str(one), str(two), str(tmp_path / "more.jsonl.gz"),
                       "--store", str(tmp_path / "db"))
    assert code == 0
    summary = json.loads(out)
    assert summary["stored"] == 4 and summary["failures"] == []
    assert set(stored(tmp_path / "db")) == {"s1", "s2", "s3"}  # the later s1 replaced it


def test_a_damaged_gzip_and_a_missing_path_are_failures_the_run_goes_past(tmp_path, capsys):
    good = tmp_path / "good.json"
    good.write_text(json.dumps(scene(1)))
    data = gzip.compress((json.dumps(scene(2)) + "\n").encode() * 3)
    (tmp_path / "cut.jsonl.gz").write_bytes(data[: len(data) // 2])
    (tmp_path / "empty").mkdir()
    code, out, _ = run(capsys, "build", str(tmp_path / "missing.json"), str(tmp_path / "empty"),
                       str(tmp_path / "cut.jsonl.gz"), str(good), "--store", str(tmp_path / "db"))
    assert code == 2
    summary = json.loads(out)
    errors = {f["file"].rsplit("/", 1)[-1]: f["error"] for f in summary["failures"]}
    assert "no such file" in errors["missing.json"]
    assert "holds no *.json" in errors["empty"]
    assert "cut.jsonl.gz" in errors and "not read" in errors["cut.jsonl.gz"]
    assert "s1" in stored(tmp_path / "db")


def test_graph_output_with_a_batch_says_what_to_use(tmp_path, capsys, mixed):
    for flags in (["-o", str(tmp_path / "g.ttl")], ["--format", "nt"]):
        code, _, err = run(capsys, "build", str(mixed), *flags)
        assert code == 2
        assert "--store DIR" in json.loads(err)["problems"][0]["expected"]
    assert not (tmp_path / "g.ttl").exists()


def test_a_batch_into_a_store_in_use_is_refused_and_leaves_it_alone(tmp_path, capsys, mixed):
    from gmark_rdf.rdf.journal import JOURNAL_NAME, JournaledStore

    holder = JournaledStore(tmp_path / "db")
    size = (tmp_path / "db" / JOURNAL_NAME).stat().st_size
    try:
        code, _, err = run(capsys, "build", str(mixed), "--store", str(tmp_path / "db"),
                           "--workers", "1")
        assert code == 4 and "in use by another process" in err
    finally:
        holder.close()
    assert (tmp_path / "db" / JOURNAL_NAME).stat().st_size == size


def test_a_batch_without_a_store_only_checks(tmp_path, capsys, mixed):
    code, out, _ = run(capsys, "build", str(mixed))
    summary = json.loads(out)
    assert code == 2 and summary["stored"] == 0 and summary["ok"] == 4 and summary["store"] is None


def test_validating_a_batch_names_the_engine_and_keeps_non_conforming_scenes_out(
        tmp_path, capsys, monkeypatch, mixed):
    from gmark_rdf import batch
    from gmark_rdf.pipeline import validate_scene_graph

    def breaks_s2(sg, level, engine):
        report, ms = validate_scene_graph(sg, level, engine)
        if sg.scene.scene_id == "s2":
            from gmark_rdf.rdf.shacl import Violation

            bad = Violation(focus="urn:x", path=None, message="broken on purpose",
                            severity="Violation", shape="urn:shape", value=None)
            report = type(report)(conforms=False, level=level, violations=(bad,),
                                  engine=report.engine)
        return report, ms

    monkeypatch.setattr(batch, "validate_scene_graph", breaks_s2)
    code, out, _ = run(capsys, "build", str(mixed), "--validate", "--level", "core",
                       "--store", str(tmp_path / "db"))
    summary = json.loads(out)
    assert code == 2 and summary["validation"]["engine"] == "shacl"
    assert summary["validation"]["level"] == "core" and summary["validation"]["ms_per_scene"] > 0
    shapes = [f for f in summary["failures"] if f["kind"] == "shapes"]
    assert [f["scene_id"] for f in shapes] == ["s2"]
    assert shapes[0]["violations"][0]["message"] == "broken on purpose"
    assert set(stored(tmp_path / "db")) == {"s1", "s4", "s5"}


@pytest.mark.parametrize("engine", ["auto", "shacl", "pyshacl"])
def test_build_and_validate_say_which_engine_ran(tmp_path, capsys, engine):
    path = tmp_path / "s.json"
    path.write_text(json.dumps(scene(7)))
    expected = "shacl" if engine == "auto" else engine
    code, out, _ = run(capsys, "build", str(path), "--validate", "--level", "core",
                       "--engine", engine, "-o", str(tmp_path / "g.nt"))
    assert code == 0
    validation = json.loads(out)["validation"]
    assert validation["engine"] == expected and validation["conforms"] is True
    for target in (path, tmp_path / "g.nt"):
        code, out, _ = run(capsys, "validate", str(target), "--level", "core",
                           "--engine", engine)
        report = json.loads(out)
        assert code == 0 and report["engine"] == expected and report["violation_count"] == 0


def test_an_engine_that_is_not_installed_is_an_input_error(tmp_path, capsys, monkeypatch):
    from gmark_rdf.rdf import shacl

    monkeypatch.setattr(shacl, "available_engines", lambda: ("pyshacl",))
    path = tmp_path / "s.json"
    path.write_text(json.dumps(scene(7)))
    for argv in (["build", str(path), "--validate"], ["validate", str(path)]):
        code, _, err = run(capsys, *argv, "--engine", "shacl")
        assert code == 2 and "not installed" in json.loads(err)["error"]
    code, out, _ = run(capsys, "build", str(path), "--validate", "--level", "core")
    assert code == 0 and json.loads(out)["validation"]["engine"] == "pyshacl"  # auto falls back


def test_a_defect_on_one_scene_exits_1_and_the_others_are_stored(tmp_path, capsys,
                                                                  monkeypatch, mixed):
    from gmark_rdf import batch
    from gmark_rdf.pipeline import build_scene_graph

    def fails_on_s4(data):
        sg = build_scene_graph(data)
        if sg.scene.scene_id == "s4":
            raise RuntimeError("a defect")
        return sg

    monkeypatch.setattr(batch, "build_scene_graph", fails_on_s4)
    for folder in (mixed / "a1.json", mixed / "a2.json"):
        (tmp_path / "ok").mkdir(exist_ok=True)
        (tmp_path / "ok" / folder.name).write_text(folder.read_text())
    (tmp_path / "ok" / "c.jsonl").write_text(json.dumps(scene(4)) + "\n")
    code, out, _ = run(capsys, "build", str(tmp_path / "ok"), "--store", str(tmp_path / "db"))
    summary = json.loads(out)
    assert code == 1 and summary["failures"][0]["kind"] == "error"
    assert "a defect" in summary["failures"][0]["error"]
    assert set(stored(tmp_path / "db")) == {"s1", "s2"}


@pytest.mark.parametrize("bad", ["-1", "two"])
def test_a_bad_worker_count_is_a_usage_error(tmp_path, capsys, mixed, bad):
    with pytest.raises(SystemExit) as exc:
        main(["build", str(mixed), "--workers", bad])
    assert exc.value.code == 2 and "number of processes" in capsys.readouterr().err
