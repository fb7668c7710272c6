"""`hil`: the testbed's one command. Each package adds its subcommands through `<pkg>.cli.register(sub)`; this
module adds the bus tools (`router`, `echo`, `list`) and gives every subcommand the common bus options."""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import math
import sys
import threading
import time
from typing import Sequence

import zenoh

from bridge import messages as m
from bridge.deployment import Deployment, add_arguments
from bridge.errors import InputError, explain, zenoh_text
from bridge.keys import Keys
from bridge.lifecycle import setup_logging, stop_on_signals
from bridge.node import Node

# Packages that contribute subcommands, imported only if present so one missing extra never breaks `hil`.
PACKAGES = ("rig.cli", "rig.em.cli", "vision.cli", "fsw_link.cli", "sessions.cli", "dashboard.cli", "bridge.testbed_cli")


def _absolute(key: str, rig: str) -> str:
    return key if key.startswith("tsat/") else f"tsat/{rig}/{key}"


def cmd_router(args: argparse.Namespace) -> int:
    """A Zenoh router in this Python process: the meeting point of a multi-machine testbed."""
    listen = args.listen or ["tcp/127.0.0.1:7447"]
    dep = Deployment(mode="router", listen=listen, connect=args.connect or [],
                     config_file=Deployment.from_args(args).config_file)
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


def cmd_echo(args: argparse.Namespace) -> int:
    """Print decoded messages on a key expression, like `ros2 topic echo`."""
    key = _absolute(args.key, args.rig)
    try:
        zenoh.KeyExpr(key)
    except zenoh.ZError as exc:
        raise InputError(f"key expression {args.key!r}", zenoh_text(exc),
                         "give one like truth/attitude, sensor/** or tsat/rig1/*/sensor/sun/3") from None
    done = threading.Event()
    lock = threading.Lock()
    seen = 0
    stop = stop_on_signals()

    def show(msg: m.Msg, k: str) -> None:
        nonlocal seen
        with lock:
            if done.is_set():
                return
            if args.json:
                sys.stdout.write(json.dumps({"key": k, **m.to_builtins(msg)}) + "\n")
            else:
                sys.stdout.write(f"--- {k}\n{json.dumps(m.to_builtins(msg), indent=2)}\n")
            sys.stdout.flush()
            seen += 1
            if args.count and seen >= args.count:
                done.set()

    with Node(f"echo-{id(show):x}", _onlooker(args), rig=args.rig, heartbeat_s=5.0) as node:
        node.subscribe(key, show)
        deadline = time.monotonic() + args.timeout if args.timeout else None
        while not (done.is_set() or stop.is_set()):
            if deadline and time.monotonic() > deadline:
                break
            done.wait(0.1)
        if node.counters["decode_errors"]:
            print(f"hil echo: {int(node.counters['decode_errors'])} undecodable payload(s) skipped", file=sys.stderr)
    return 0 if (not args.count or seen >= args.count) else 1


def live_nodes(node: Node, wait_s: float) -> dict[str, m.NodeHealth | None]:
    """Nodes whose liveliness token is up now, with their latest heartbeat (None if none arrived in `wait_s`)."""
    beats: dict[str, m.NodeHealth] = {}
    node.subscribe(node.keys.health("*"), lambda h, _k: beats.__setitem__(h.node, h), m.NodeHealth)
    time.sleep(wait_s)
    alive = sorted({str(r.ok.key_expr).rsplit("/", 1)[-1]
                    for r in node.session.liveliness().get(node.keys.alive("*"), timeout=2.0) if r.ok})
    return {n: beats.get(n) for n in alive if n != node.name}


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


def finite_float(text: str) -> float:
    """argparse's float, without NaN and the infinities (no option of any command means them)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def _finite_floats(parser: argparse.ArgumentParser) -> None:
    """Every float option of every subcommand refuses NaN and infinities."""
    for action in parser._actions:
        if action.type is float:
            action.type = finite_float
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                _finite_floats(child)


def _add_bus_options(parser: argparse.ArgumentParser) -> None:
    """Give every leaf subcommand the common bus options (nested subcommands included)."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        if not any("--rig" in a.option_strings for a in parser._actions):
            add_arguments(parser)
        return
    for child in subs[0].choices.values():
        _add_bus_options(child)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hil", description="TSat maglev 1-DOF hardware-in-the-loop testbed")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("router", help="run a Zenoh router (multi-machine testbed)")
    p.set_defaults(func=cmd_router)

    p = sub.add_parser("echo", help="print decoded messages on a key expression")
    p.add_argument("key", help="key expression, absolute (tsat/rig1/truth/**) or relative to the rig (truth/**)")
    p.add_argument("--count", type=int, default=0, help="exit after N messages")
    p.add_argument("--json", action="store_true", help="one JSON object per line")
    p.add_argument("--timeout", type=float, default=0, help="give up after S seconds")
    p.set_defaults(func=cmd_echo)

    p = sub.add_parser("list", help="show live nodes and their counters")
    p.add_argument("--wait", type=float, default=1.5, help="seconds to collect heartbeats")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_list)

    for mod in PACKAGES:
        try:
            module = importlib.import_module(mod)
        except ModuleNotFoundError as exc:
            if exc.name and mod.startswith(exc.name):
                continue
            raise
        module.register(sub)
    _add_bus_options(parser)
    _finite_floats(parser)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run one `hil` command. Every error ends as one line on stderr naming the input and the fix (bridge.errors):
    exit 2 for bad input, 1 for anything unexpected (traceback only with -v), 130 on Ctrl-C."""
    args = build_parser().parse_args(argv)  # a malformed command line: argparse's usage line, exit 2
    setup_logging(args.verbose)
    prog = f"hil {args.command}"
    try:
        try:
            Keys(args.rig)  # the rig id early, with a clear message
        except ValueError as exc:
            raise InputError(f"--rig {args.rig}", str(exc), "give a plain name such as rig1") from None
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130
    except Exception as exc:
        logging.getLogger("hil").debug("%s failed", prog, exc_info=True)
        line, status = explain(exc, args)
        print(f"{prog}: {line}", file=sys.stderr, flush=True)
        return status


if __name__ == "__main__":
    sys.exit(main())
