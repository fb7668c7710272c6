"""`hil record`, `hil sessions recover`, `hil analyze`, `hil replay`, `hil procedures`, `hil run`,
`hil session-manager`: the sessions package's commands."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from bridge.deployment import Deployment
from bridge.lifecycle import stop_on_signals
from bridge.node import Node


def parse_meta(items: list[str] | None) -> dict[str, dict[str, str]]:
    """`--meta k=v` into the `session` record, `--meta record.k=v` into the metadata record named `record`."""
    out: dict[str, dict[str, str]] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise SystemExit(f"hil: --meta {item!r}: expected KEY=VALUE or RECORD.KEY=VALUE")
        record, _, name = key.rpartition(".")
        out.setdefault(record or "session", {})[name] = value
    return out


def cmd_record(args: argparse.Namespace) -> int:
    from sessions.recorder import record

    meta = parse_meta(args.meta)
    stop = stop_on_signals()
    with Node(args.name, Deployment.from_args(args), rig=args.rig) as node:
        print(f"hil record: recording {node.keys.all} to {args.out}", flush=True)
        result = record(node, Path(args.out), meta, stop, duration_s=args.duration, flush_every_s=args.flush_every)
    print(json.dumps(result), flush=True)
    if result["dropped"]:
        print(f"hil record: WARNING: {result['dropped']} message(s) were not recorded (disk too slow)",
              file=sys.stderr)
    return 1 if "error" in result else 0


def cmd_recover(args: argparse.Namespace) -> int:
    from sessions.recover import recover

    src = Path(args.file)
    if not src.is_file():
        print(f"hil sessions recover: {src}: no such file", file=sys.stderr)
        return 2
    r = recover(src, args.out)
    state = "was already complete" if r.complete else f"was cut short ({r.stopped_at or 'no footer'})"
    print(f"{args.out or src}: {r.messages} messages on {r.channels} channels, {r.metadata} metadata records; "
          f"the input {state}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("record", help="record every message of the rig to one MCAP file",
                       description="Record tsat/<rig>/** into an indexed, zstd-chunked MCAP (Foxglove-readable).")
    p.add_argument("--out", required=True, metavar="FILE.mcap", help="the session file to write")
    p.add_argument("--meta", action="append", metavar="[RECORD.]KEY=VALUE",
                   help="metadata: operator=..., notes=..., or into a named record (procedure.name=...)")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds (default: until SIGINT/SIGTERM)")
    p.add_argument("--flush-every", type=float, default=0.5, metavar="S",
                   help="close a chunk at least this often (crash safety; default 0.5 s)")
    p.add_argument("--name", default="recorder", help="node name on the bus (default recorder)")
    p.set_defaults(func=cmd_record)

    p = sub.add_parser("sessions", help="session file tools")
    ss = p.add_subparsers(dest="sessions_command", required=True, metavar="COMMAND")
    r = ss.add_parser("recover", help="rewrite a truncated recording into a valid, indexed MCAP")
    r.add_argument("file", metavar="FILE.mcap")
    r.add_argument("--out", metavar="OUT.mcap", help="write here instead of replacing FILE")
    r.set_defaults(func=cmd_recover)
