"""``gmark msg``: V2X evidence messages (``gmark_rdf.comm``) — encode, inspect, render as RDF.

    gmark msg encode SCENE [--out SET.json]         every CAV's message of every frame
    gmark msg inspect SET.json                      the messages decoded, in units
    gmark msg rdf SET.json [--frame F] [--message M] [--format ttl|nt|jsonld] [-o FILE]

A message set (the JSON envelope of base64 UPER messages, ``gmark_rdf/comm/envelope.py``) is
also what ``gmark build``, ``gmark answer`` and ``POST /kg`` (as ``application/vnd.gmark.v2x+
json``) take in place of a scene JSON. A refused message exits 2 naming the message and field.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from gmark_rdf.cli.common import print_json, read_json, write_atomic
from gmark_rdf.errors import InputError, Problem

COMMANDS = {"msg": "V2X evidence messages: encode a scene, inspect a message set, render RDF"}


def _encode(args: argparse.Namespace) -> int:
    import base64

    from gmark_rdf.comm.envelope import scene_to_message_set

    env = scene_to_message_set(read_json(args.scene))
    text = json.dumps(env, indent=1) + "\n"
    sizes = [len(base64.b64decode(m)) for m in env["frames"][-1]["messages"]]
    if args.out:
        write_atomic(Path(args.out), text.encode("utf-8"))
        print_json({"out": args.out, "scene_id": env["scene_id"], "frames": len(env["frames"]),
                    "ego_station_id": env["ego_station_id"],
                    "current_frame_message_bytes": sizes})
    else:
        sys.stdout.write(text)
    return 0


def _inspect(args: argparse.Namespace) -> int:
    from gmark_rdf.comm.envelope import describe_message_set

    print_json(describe_message_set(_message_set(args.messages)))
    return 0


def _rdf(args: argparse.Namespace) -> int:
    from gmark_rdf.comm.envelope import message_bytes
    from gmark_rdf.comm.rdf import message_text
    from gmark_rdf.rdf.materialize import text_quads
    from gmark_rdf.rdf.store import serialize_quads

    env = _message_set(args.messages)
    frames = message_bytes(env)
    f = args.frame if args.frame >= 0 else len(frames) + args.frame
    if not 0 <= f < len(frames) or not 0 <= args.message < len(frames[f]):
        raise InputError("no such message", [Problem(
            pointer=f"/frames/{args.frame}/messages/{args.message}", found="nothing there",
            expected=f"a frame in 0..{len(frames) - 1} (or negative from the end) and a "
                     "message index of that frame")])
    from gmark_rdf.comm.codec import peek_station_id

    data = frames[f][args.message]
    ego = peek_station_id(data) == env["ego_station_id"]
    text = message_text(data, "ego" if ego else "partner", f"/frames/{f}/messages/{args.message}")
    out = serialize_quads(text_quads(text), args.format)
    if args.output:
        write_atomic(Path(args.output), out)
        print_json({"output": args.output, "format": args.format, "triples": text.triples})
    else:
        sys.stdout.write(out.decode("utf-8"))
    return 0


def _message_set(path: str) -> dict:  # type: ignore[type-arg]
    raw = read_json(path)
    if not (isinstance(raw, dict) and raw.get("format") == "gmark-v2x-set"):
        raise InputError(f"{path} is not a message set", [Problem(
            pointer="/format", found=repr(raw.get("format") if isinstance(raw, dict) else raw)[:80],
            expected="'gmark-v2x-set' (write one with `gmark msg encode SCENE --out F`)")])
    return raw


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = subparsers.add_parser("msg", help=COMMANDS["msg"], description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="msg_command", metavar="SUBCOMMAND", required=True)
    e = sub.add_parser("encode", help="scene JSON -> message set (one message per CAV and frame)")
    e.add_argument("scene", metavar="SCENE", help="scene JSON file, or - for stdin")
    e.add_argument("--out", help="message set (JSON) to write; default: stdout")
    e.set_defaults(handler=_encode)
    i = sub.add_parser("inspect", help="decode a message set into readable JSON")
    i.add_argument("messages", metavar="SET", help="message set JSON (gmark msg encode)")
    i.set_defaults(handler=_inspect)
    r = sub.add_parser("rdf", help="one message as its local evidence graph")
    r.add_argument("messages", metavar="SET", help="message set JSON (gmark msg encode)")
    r.add_argument("--frame", type=int, default=-1, help="frame index (default -1: current)")
    r.add_argument("--message", type=int, default=0, help="message index in the frame")
    r.add_argument("--format", choices=("ttl", "nt", "jsonld"), default="ttl")
    r.add_argument("-o", "--output", help="file to write (default: stdout)")
    r.set_defaults(handler=_rdf)


if __name__ == "__main__":  # pragma: no cover
    sys.exit("use: gmark msg ...")
