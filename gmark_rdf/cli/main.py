"""The ``gmark`` command. Thin: parses arguments, calls one library function, prints the result.

Each command group lives in its own module exposing ``COMMANDS`` (command name -> one-line
help) and ``register(subparsers)``; this module owns the one mapping from domain errors to exit
codes.

Start-up is kept short (README, "Start-up"): a command module imports only the standard library
and :mod:`gmark_rdf.errors` at its top, heavy libraries inside its handlers, and only the module
of the command being run is asked to ``register`` its full argument definitions (which may need
constants of heavy modules, e.g. the detection profiles); every other command is listed from
``COMMANDS`` alone, so ``gmark --help`` imports no numpy, rdflib or pyoxigraph.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from collections.abc import Sequence

from gmark_rdf.errors import (
    GmarkError,
    InputError,
    ModelsUnavailableError,
    NotFoundError,
    StoreUnavailableError,
)

# One line per command group; each module registers its subcommands.
COMMAND_MODULES: tuple[str, ...] = (
    "gmark_rdf.cli.build",
    "gmark_rdf.cli.kg",
    "gmark_rdf.cli.bench",
    "gmark_rdf.cli.serve",
    "gmark_rdf.cli.sim",
    "gmark_rdf.cli.train",
    "gmark_rdf.cli.report",
    "gmark_rdf.cli.msg",
)

EXIT_OK = 0
EXIT_ERROR = 1
EXIT_INPUT = 2
EXIT_NOT_FOUND = 3
EXIT_UNAVAILABLE = 4


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The ``gmark`` parser, with full definitions for the command that ``argv`` names (every
    command when ``argv`` is None) and a one-line entry for each other command."""
    parser = argparse.ArgumentParser(
        prog="gmark",
        description="Provenance-aware cooperative knowledge graphs for connected vehicles.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    # the top-level parser takes no option with a value, so the first word that is not an
    # option is the command
    chosen = None if argv is None else next((a for a in argv if not a.startswith("-")), "")
    for name in COMMAND_MODULES:
        module = importlib.import_module(name)
        commands: dict[str, str] = module.COMMANDS
        if chosen is None or chosen in commands:
            module.register(sub)
        else:
            for command, help_text in commands.items():
                sub.add_parser(command, help=help_text)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    try:
        code = args.handler(args)
    except InputError as exc:
        print(json.dumps(exc.to_dict(), indent=2), file=sys.stderr)
        return EXIT_INPUT
    except ModelsUnavailableError as exc:  # --heads learned without usable models: the input
        print(json.dumps({"error": str(exc)}), file=sys.stderr)
        return EXIT_INPUT
    except NotFoundError as exc:
        print(json.dumps({"error": str(exc)}), file=sys.stderr)
        return EXIT_NOT_FOUND
    except StoreUnavailableError as exc:
        print(json.dumps({"error": str(exc)}), file=sys.stderr)
        return EXIT_UNAVAILABLE
    except GmarkError as exc:
        print(json.dumps({"error": str(exc)}), file=sys.stderr)
        return EXIT_ERROR
    except BrokenPipeError:  # `gmark … | head`: the reader left; not an error of ours
        sys.stderr.close()
        return EXIT_OK
    return int(code or EXIT_OK)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
