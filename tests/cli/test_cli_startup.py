"""Start-up: ``gmark --help`` and ``gmark schema`` load no heavy library, only the command being
run registers its full arguments, and the short listing matches the full one.

Behaviour, not timing: which modules a fresh interpreter holds after a command (the times are
printed by ``bench/cli_startup.py``).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from gmark_rdf.cli import main as cli

ROOT = Path(__file__).resolve().parents[2]
HEAVY = ("numpy", "scipy", "rdflib", "pyoxigraph", "pyshacl", "shacl", "fastapi", "uvicorn",
         "sklearn", "jsonschema", "jsonschema_rs", "tqdm", "PIL", "matplotlib")


def modules_after(*argv: str, stdin: str = "") -> set[str]:
    """The heavy top-level modules loaded by ``gmark argv...`` in a fresh interpreter."""
    code = (
        "import contextlib, io, json, sys\n"
        "from gmark_rdf.cli.main import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    try:\n"
        f"        main({list(argv)!r})\n"
        "    except SystemExit:\n"
        "        pass\n"
        f"print(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}} & {set(HEAVY)!r})))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, input=stdin, timeout=120, check=True)
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


@pytest.mark.parametrize("argv", [("--help",), ("schema",), ("build", "--help"),
                                  ("validate", "--help"), ("serve", "--help"), ()],
                         ids=["help", "schema", "build-help", "validate-help", "serve-help",
                              "no-command"])
def test_help_and_schema_load_no_heavy_library(argv):
    assert modules_after(*argv) == set()


def test_answer_loads_neither_pyshacl_nor_scipy_nor_the_service(tmp_path):
    from tests.conftest import random_scene

    scene = tmp_path / "s.json"
    scene.write_text(json.dumps(random_scene(3)))
    loaded = modules_after("answer", str(scene), "--task", "all")
    assert {"numpy", "pyoxigraph"} <= loaded  # it did answer
    assert loaded.isdisjoint({"pyshacl", "scipy", "sklearn", "fastapi", "uvicorn", "tqdm"})


def test_report_help_does_not_load_matplotlib():
    # the figures' library is imported when figures are drawn, not to list the options
    assert "matplotlib" not in modules_after("report", "--help")


def test_the_short_listing_names_every_command_with_its_full_help():
    full = cli.build_parser(None)
    short = cli.build_parser(["--help"])

    def listing(parser):
        sub = next(a for a in parser._actions if a.dest == "command")
        return [(c.dest, c.help) for c in sub._choices_actions]

    assert listing(short) == listing(full)
    declared = {name for m in cli.COMMAND_MODULES
                for name in __import__(m, fromlist=["COMMANDS"]).COMMANDS}
    assert {name for name, _ in listing(full)} == declared


def test_only_the_chosen_command_module_registers_its_arguments():
    parser = cli.build_parser(["build", "x.json"])
    sub = next(a for a in parser._actions if a.dest == "command")
    build_options = {o for a in sub.choices["build"]._actions for o in a.option_strings}
    assert {"--store", "--workers", "--engine", "--validate"} <= build_options
    sim_options = {o for a in sub.choices["sim"]._actions for o in a.option_strings}
    assert "--scenes" not in sim_options  # listed, not registered


def test_a_mistyped_command_lists_the_commands(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["biuld"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "invalid choice: 'biuld'" in err and "'build'" in err and "'sim'" in err
