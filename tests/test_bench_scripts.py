"""The latency benchmark keeps running (smoke test on tiny inputs; it asserts no timings)."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run_kg_latency(*args: str) -> str:
    return subprocess.run(
        [sys.executable, str(ROOT / "bench" / "kg_latency.py"), *args],
        check=True,
        capture_output=True,
        text=True,
        timeout=600,
    ).stdout


@pytest.mark.slow
def test_kg_latency_benchmark_runs_and_reports_every_target():
    out = _run_kg_latency("--scenes", "4", "--big", "1", "--rdflib-scenes", "2")
    for line in (
        "in-memory KG + Q1-Q4",
        "+ RDF + SPARQL answers",
        "us/triple (target <= 1 ms + 2.5 us/triple: met on",
        "6-CAV scene KG + Q1-Q4",
        "ratio rdflib/pyoxigraph",
    ):
        assert line in out
    assert "kg_plus_answers_ms" in out and "materialize_ms" in out


@pytest.mark.slow
def test_kg_latency_compares_the_in_memory_path_writing_and_ingest_with_a_git_revision():
    out = _run_kg_latency("--scenes", "3", "--big", "1", "--compare-with", "HEAD", "--rounds", "2")
    assert "load average" in out
    steps: dict[str, set[str]] = {}
    for line in out.splitlines():
        words = line.split()
        if "median triples" in line:
            steps[words[0]] = set()
        elif "ratio" in line and steps:
            steps[list(steps)[-1]].add(words[0])
    assert set(steps) >= {"sim", "6cav"}
    assert all(s == {"kg_answers", "write", "ingest"} for s in steps.values()), steps


@pytest.mark.slow
def test_cli_startup_benchmark_runs_and_reports_every_command():
    import json

    out = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "cli_startup.py"), "--runs", "1", "--batch-runs",
         "1", "--batch-scenes", "24", "--workers", "0", "1", "--kit-frames", "30"],
        check=True, capture_output=True, text=True, timeout=600,
    ).stdout
    report = json.loads(out)
    assert set(report["commands"]["this"]) == {"python_startup", "help", "schema", "answer",
                                               "validate_6cav_core"}
    assert report["commands"]["this"]["validate_6cav_core"]["engine"] == "shacl"
    assert set(report["batch_build_by_workers"]) == {"0", "1"}
    assert report["inputs"]["answer_scene"]["agents"] == 2 and "loadavg_before" in report
