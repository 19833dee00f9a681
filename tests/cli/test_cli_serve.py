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


def test_a_models_folder_that_does_not_exist_is_refused_at_start(monkeypatch, tmp_path, capsys):
    """GMARK_MODELS_DIR naming no folder would answer with the rule heads unannounced (the
    default is learned when the folder holds the models): refused before serving."""
    import uvicorn

    served: list[object] = []
    monkeypatch.setattr(uvicorn, "run", lambda app, **kw: served.append(app))  # never serve
    missing = tmp_path / "no-such-models"
    monkeypatch.setenv("GMARK_MODELS_DIR", str(missing))
    assert main(["serve", "--memory", "--port", "1"]) != 0
    err = json.loads(capsys.readouterr().err)["error"]
    assert f"GMARK_MODELS_DIR='{missing}'" in err
    assert "no folder" in err and "gmark train --out" in err and "unset" in err
    (tmp_path / "file").write_text("")
    monkeypatch.setenv("GMARK_MODELS_DIR", str(tmp_path / "file"))
    assert main(["serve", "--memory", "--port", "1"]) != 0
    assert "not a folder" in json.loads(capsys.readouterr().err)["error"]
    assert not served
