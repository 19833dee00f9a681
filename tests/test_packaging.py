"""The wheel carries the ontology, shapes, queries and the query page's YASGUI, so an
installed package finds them; the build hook that installs YASGUI fails clearly without npm."""

import importlib.util
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_wheel_contains_ontology_shapes_and_queries(tmp_path):
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--quiet",
            "-w",
            str(tmp_path),
            str(ROOT),
        ],
        check=True,
        capture_output=True,
    )
    wheel = next(tmp_path.glob("gmark_rdf-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    for kind, folder in (
        ("ontology", ROOT / "ontology"),
        ("shapes", ROOT / "shapes"),
        ("queries", ROOT / "queries"),
    ):
        for f in folder.iterdir():
            assert f"gmark_rdf/_resources/{kind}/{f.name}" in names
    assert "gmark_rdf/py.typed" in names
    for name in ("vendor/yasgui.min.js", "vendor/yasgui.min.css", "vendor/NOTICE.txt",
                 "view.js", "query.js", "gmark.css"):
        assert f"gmark_rdf/service/static/{name}" in names
    for page in ("view.html", "scenes.html", "sparql.html"):
        assert f"gmark_rdf/service/templates/{page}" in names


def _hook():
    spec = importlib.util.spec_from_file_location("hatch_build", ROOT / "hatch_build.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_editable_checkout_has_the_built_assets():
    hook = _hook()
    assert hook.assets_current(ROOT), "run pip install -e . (the build runs npm ci)"


def test_build_without_npm_says_what_to_install(tmp_path, monkeypatch):
    hook = _hook()
    (tmp_path / "web").mkdir()
    shutil.copy(ROOT / "web" / "package-lock.json", tmp_path / "web")
    monkeypatch.setattr(hook.shutil, "which", lambda _name: None)
    with pytest.raises(hook.WebAssetsError, match=r"needs npm .*apt-get install -y nodejs npm"):
        hook.build_web_assets(tmp_path)
    (tmp_path / "web" / "package-lock.json").unlink()
    with pytest.raises(hook.WebAssetsError, match=r"package-lock\.json is missing"):
        hook.build_web_assets(tmp_path)
