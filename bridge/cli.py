"""`hil`: the testbed's one command. This module adds the bus tools (`router`, `echo`, `list`) and the operator's
one-shot commands (`ppu`, `fault`: bridge/operator_cli.py); every other subcommand comes from a
package's `cli.register(sub)`, found through its entry point and loaded only when asked for (bridge/commands.py)."""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import threading
import time
from collections import deque
from dataclasses import replace
from typing import Any, Sequence

import msgspec

import zenoh

from bridge import messages as m
from bridge import trust
from bridge import operator_cli
from bridge.commands import PluginError, bus_options, finite_float, registrars
from bridge.deployment import Deployment
from bridge.errors import InputError, explain, positional_names, zenoh_text
from bridge.keys import Keys
from bridge.lifecycle import closable_stdout, setup_logging, stop_on_signals
from bridge.node import Node
from bridge.peers import live_peers

BUILTIN = ("router", "echo", "list", "ppu", "fault")


def _absolute(key: str, rig: str) -> str:
    return key if key.startswith("tsat/") else f"tsat/{rig}/{key}"


def cmd_router(args: argparse.Namespace) -> int:
    """A Zenoh router in this Python process: the meeting point of a multi-machine testbed."""
    listen = args.listen or [f"{'tls' if args.tls else 'tcp'}/127.0.0.1:7447"]
    dep = replace(Deployment.from_args(args), mode="router", listen=listen, connect=args.connect or [],
                  tls_role=trust.ROUTER)
    stop = stop_on_signals()
    with Node("router", dep, rig=args.rig):
        print(f"hil router listening on {', '.join(listen)}", flush=True)
        stop.wait()
    return 0


def _onlooker(args: argparse.Namespace) -> Deployment:
    """A deployment that joins the bus but never becomes the embedded meeting point: a look at the bus must not
    take the rendezvous port from a testbed that is just starting."""
    dep = Deployment.from_args(args)
    dep.may_host = False
    return dep


def _field(obj: Any, path: str) -> Any:
    """The `a.b.0` part of a message as plain data (`ros2 topic echo --field`); KeyError/IndexError if absent."""
    for part in path.split("."):
        obj = obj[int(part)] if isinstance(obj, (list, tuple)) else obj[part]
    return obj


def rate_report(times: Sequence[float]) -> str:
    """`ros2 topic hz`'s report of a window of arrival times (here testbed `t`, so a fast-mode run shows the rate
    in testbed seconds)."""
    gaps = [b - a for a, b in zip(times, times[1:])]
    if not gaps or times[-1] <= times[0]:
        return "no new messages"
    mean = sum(gaps) / len(gaps)
    std = (sum((g - mean) ** 2 for g in gaps) / len(gaps)) ** 0.5
    return (f"average rate: {len(gaps) / (times[-1] - times[0]):.3f}\n"
            f"\tmin: {min(gaps):.3f}s max: {max(gaps):.3f}s std dev: {std:.5f}s window: {len(times)}")


def cmd_echo(args: argparse.Namespace) -> int:
    """Print decoded messages on a key expression, like `ros2 topic echo` (or their rate, like `ros2 topic hz`)."""
    if args.window < 2:
        print(f"hil echo: --window {args.window}: a rate needs at least 2 messages", file=sys.stderr)
        return 2
    key = _absolute(args.key, args.rig)
    try:
        zenoh.KeyExpr(key)
    except zenoh.ZError as exc:
        raise InputError(f"key expression {args.key!r}", zenoh_text(exc),
                         "give one like truth/attitude, sensor/** or tsat/rig1/*/sensor/sun/3") from None
    done = threading.Event()
    lock = threading.Lock()
    seen = 0
    bad_field: list[str] = []
    windows: dict[str, deque[float]] = {}
    stop = stop_on_signals()
    out = closable_stdout()  # its reader gone (`hil echo ... | head`), echo has nothing left to do

    def show(msg: m.Msg, k: str) -> None:
        nonlocal seen
        with lock:
            if done.is_set():
                return
            if args.rate:
                windows.setdefault(k, deque(maxlen=args.window)).append(msg.t)
                return
            data: Any = m.to_builtins(msg)
            if args.field:
                try:
                    data = _field(data, args.field)
                except (KeyError, IndexError, ValueError, TypeError):
                    bad_field.append(f"hil echo: {k} has no field {args.field!r} (a {type(msg).__name__}: "
                                     f"{', '.join(msgspec.structs.asdict(msg))}); --field takes a dotted path like q.3")
                    done.set()
                    return
            if args.json:
                sys.stdout.write(json.dumps({"key": k, "data": data} if args.field else {"key": k, **data}) + "\n")
            else:
                sys.stdout.write(f"--- {k}\n{json.dumps(data, indent=2)}\n")
            sys.stdout.flush()
            seen += 1
            if args.count and seen >= args.count:
                done.set()

    with Node(f"echo-{id(show):x}", _onlooker(args), rig=args.rig, heartbeat_s=5.0) as node:
        node.subscribe(key, show)
        deadline = time.monotonic() + args.timeout if args.timeout else None
        report_at = time.monotonic() + 1.0
        while not (done.is_set() or stop.is_set() or out.closed.is_set()):
            if deadline and time.monotonic() > deadline:
                break
            done.wait(0.1)
            if args.rate and time.monotonic() >= report_at:
                report_at += 1.0
                with lock:
                    reports = {k: rate_report(list(w)) for k, w in sorted(windows.items())}
                for k, text in reports.items():
                    print(f"{k}: {text}" if len(reports) > 1 else text, flush=True)
                seen += 1 if reports else 0
                if args.count and seen >= args.count:
                    break
        if node.counters["decode_errors"]:
            print(f"hil echo: {int(node.counters['decode_errors'])} undecodable payload(s) skipped", file=sys.stderr)
    if bad_field:
        print(bad_field[0], file=sys.stderr)
        return 2
    return 0 if (not args.count or seen >= args.count) else 1


def live_nodes(node: Node, wait_s: float) -> dict[str, m.NodeHealth | None]:
    """Nodes whose liveliness token is up now, with their latest heartbeat (None if none arrived in `wait_s`)."""
    beats: dict[str, m.NodeHealth] = {}
    node.subscribe(node.keys.health("*"), lambda h, _k: beats.__setitem__(h.node, h), m.NodeHealth)
    time.sleep(wait_s)
    return {n: beats.get(n) for n in sorted(live_peers(node, timeout_s=2.0))}


def cmd_list(args: argparse.Namespace) -> int:
    """Show the live nodes and their counters."""
    with Node(f"list-{time.monotonic_ns():x}", _onlooker(args), rig=args.rig, heartbeat_s=60) as node:
        nodes = live_nodes(node, args.wait)
    if args.json:
        print(json.dumps({n: (m.to_builtins(h) if h else None) for n, h in nodes.items()}))
        return 0
    if not nodes:
        print(f"no live nodes on rig {args.rig}")
    for name, h in nodes.items():
        if h is None:
            print(f"{name:<16} (alive, no heartbeat yet)")
            continue
        counters = " ".join(f"{k}={v:g}" for k, v in sorted(h.counters.items()))
        print(f"{name:<16} pid={h.pid:<7} up={h.uptime_s:7.1f}s {counters}")
    return 0


def _finite_floats(parser: argparse.ArgumentParser) -> None:
    """Every float option of every subcommand refuses NaN and infinities."""
    for action in parser._actions:
        if action.type is float:
            action.type = finite_float
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                _finite_floats(child)


def _command(argv: Sequence[str]) -> str | None:
    """The subcommand named on the command line (the first word that is not an option of `hil` itself)."""
    return next((a for a in argv if not a.startswith("-")), None)


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The parser for `argv`: the bus tools, and the registrar of the command it names (all of them if it names
    none, so that `hil --help` lists every command)."""
    parser = argparse.ArgumentParser(prog="hil", description="TSat maglev 1-DOF hardware-in-the-loop testbed")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = bus_options(sub.add_parser("router", help="run a Zenoh router (multi-machine testbed)"))
    p.set_defaults(func=cmd_router)

    p = bus_options(sub.add_parser("echo", help="print decoded messages on a key expression"))
    p.add_argument("key", help="key expression, absolute (tsat/rig1/truth/**) or relative to the rig (truth/**)")
    p.add_argument("--count", type=int, default=0, help="exit after N messages (with --rate: N reports)")
    p.add_argument("--once", dest="count", action="store_const", const=1, help="exit after the first message")
    p.add_argument("--field", help="print only this part of each message, a dotted path (q.3, counters.msgs_in)")
    p.add_argument("--json", action="store_true", help="one JSON object per line")
    p.add_argument("--rate", action="store_true", help="print the rate once a second instead, like `ros2 topic hz` "
                                                        "(over the messages' testbed time)")
    p.add_argument("--window", type=int, default=100, help="messages the rate is taken over (default 100)")
    p.add_argument("--timeout", type=float, default=0, help="give up after S seconds")
    p.set_defaults(func=cmd_echo)

    p = bus_options(sub.add_parser("list", help="show live nodes and their counters"))
    p.add_argument("--wait", type=float, default=1.5, help="seconds to collect heartbeats")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_list)

    operator_cli.register(sub)
    command = _command(sys.argv[1:] if argv is None else argv)
    if command not in BUILTIN:
        for register in registrars(command):
            register(sub)
    _finite_floats(parser)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run one `hil` command. Every error ends as one line on stderr naming the input and the fix (bridge.errors):
    exit 2 for bad input, 1 for anything unexpected (traceback only with -v), 130 on Ctrl-C."""
    # Before anything imports numpy (no command does at import): the nodes' linear algebra is 3x3 to 7x7, and
    # OpenBLAS's idle worker threads spin for a while after each call, so one node's BLAS pool takes CPU from the
    # others; the nodes a supervisor starts inherit it. An operator's own value is kept.
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    closable_stdout()  # a reader that goes away (`| head`) ends the output, not the command
    try:
        parser = build_parser(argv)
    except PluginError as exc:
        print(f"hil: {exc}", file=sys.stderr)
        return 2
    args = parser.parse_args(argv)  # a malformed command line: argparse's usage line, exit 2
    setup_logging(args.verbose)
    prog = f"hil {args.command}"
    try:
        if hasattr(args, "rig"):
            try:
                Keys(args.rig)  # the rig id early, with a clear message
            except ValueError as exc:
                raise InputError(f"--rig {args.rig}", str(exc), "give a plain name such as rig1") from None
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130
    except Exception as exc:
        logging.getLogger("hil").debug("%s failed", prog, exc_info=True)
        line, status = explain(exc, args, positional_names(parser))
        print(f"{prog}: {line}", file=sys.stderr, flush=True)
        return status


if __name__ == "__main__":
    sys.exit(main())
