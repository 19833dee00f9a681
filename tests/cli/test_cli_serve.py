"""``gmark serve`` refuses a bad store folder or setting with a message, before serving."""

import json

from gmark_rdf.cli.main import main


def test_a_folder_that_is_no_store_is_refused(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("mine")
    assert main(["serve", "--data", str(tmp_path), "--port", "1"]) != 0
    err = json.loads(capsys.readouterr().err)
    assert "neither empty nor a gmark store folder" in err["error"]
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_a_bad_setting_names_the_variable(monkeypatch, capsys):
    monkeypatch.setenv("GMARK_STORE_ENGINE", "sqlite")
    assert main(["serve", "--memory", "--port", "1"]) != 0
    err = json.loads(capsys.readouterr().err)
    assert "GMARK_STORE_ENGINE='sqlite'" in err["error"] and "rocksdb" in err["error"]


def test_a_store_in_use_is_refused(tmp_path, capsys):
    from gmark_rdf.rdf.journal import JournaledStore

    holder = JournaledStore(tmp_path / "db")
    try:
        assert main(["serve", "--data", str(tmp_path / "db"), "--port", "1"]) != 0
        assert "in use by another process" in json.loads(capsys.readouterr().err)["error"]
    finally:
        holder.close()
