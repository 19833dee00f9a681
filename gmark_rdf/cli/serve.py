"""``gmark serve``: run the HTTP service (uvicorn) over an embedded, in-memory or remote store."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

COMMANDS = {"serve": "run the HTTP API (POST /kg, /sparql, answers, traces)"}


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("serve", help=COMMANDS["serve"])
    p.add_argument("--host", default=None, help="bind address (default 127.0.0.1)")
    p.add_argument("--port", type=_port, default=None, help="port, 1-65535 (default 8000)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--data", metavar="DIR", help="embedded on-disk store folder (default)")
    p.add_argument("--store-engine", choices=("auto", "journal", "rocksdb"), default=None,
                   help="store kept in --data: journal = served from memory, every write "
                        "journaled (fast; data must fit in RAM), rocksdb = pyoxigraph's "
                        "RocksDB store; auto (default) = what the folder holds, else journal")
    where.add_argument("--memory", action="store_true", help="in-memory store (lost on exit)")
    where.add_argument("--store-url", metavar="URL",
                       help="remote SPARQL 1.1 Protocol + Graph Store Protocol server")
    p.add_argument("--env-file", help="read GMARK_* settings from this file too")
    p.add_argument("--log-level", default="warning")
    p.set_defaults(handler=cmd_serve)


def _port(text: str) -> int:
    if not text.isdigit() or not 1 <= int(text) <= 65535:
        raise argparse.ArgumentTypeError(f"{text!r} is not a TCP port (1-65535)")
    return int(text)


def cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn
    from pydantic import ValidationError

    from gmark_rdf.errors import ConfigError
    from gmark_rdf.service import Settings, create_app
    from gmark_rdf.service.app import open_store

    overrides: dict[str, Any] = {}
    if args.data:
        overrides["data_dir"] = args.data
    if args.memory:
        overrides["memory"] = True
    if args.store_url:
        overrides["store_url"] = args.store_url
    if args.store_engine:
        overrides["store_engine"] = args.store_engine
    if args.env_file and not Path(args.env_file).is_file():
        raise ConfigError(f"--env-file {args.env_file}: no such file")
    try:
        settings = Settings(_env_file=args.env_file, **overrides)  # type: ignore[call-arg]
    except ValidationError as exc:
        bad = "; ".join(f"GMARK_{'_'.join(map(str, e['loc'])).upper()}={e['input']!r}: "
                        f"{e['msg']}" for e in exc.errors())
        raise ConfigError(f"invalid setting(s): {bad}") from None
    store = open_store(settings)  # before uvicorn: a bad folder is a clear error, not a traceback
    uvicorn.run(create_app(settings, store), host=args.host or "127.0.0.1",
                port=8000 if args.port is None else args.port, log_level=args.log_level,
                access_log=False)
    return 0
