"""The wheel carries the ontology, shapes and queries, so an installed package finds them."""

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
