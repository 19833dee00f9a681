"""The ``gmark`` command. Thin: parses arguments, calls one library function, prints the result.

Each command group lives in its own module exposing ``register(subparsers)``; this module owns
the one mapping from domain errors to exit codes.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from collections.abc import Sequence

from gmark_rdf.errors import GmarkError, InputError, NotFoundError, StoreUnavailableError

# One line per command group; each module registers its subcommands.
COMMAND_MODULES: tuple[str, ...] = (
    "gmark_rdf.cli.kg",
    "gmark_rdf.cli.bench",
    "gmark_rdf.cli.serve",
    "gmark_rdf.cli.sim",
    "gmark_rdf.cli.train",
)

EXIT_OK = 0
EXIT_ERROR = 1
EXIT_INPUT = 2
EXIT_NOT_FOUND = 3
EXIT_UNAVAILABLE = 4


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gmark",
        description="Provenance-aware cooperative knowledge graphs for connected vehicles.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code = args.handler(args)
    except InputError as exc:
        print(json.dumps(exc.to_dict(), indent=2), file=sys.stderr)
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
