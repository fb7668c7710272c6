"""`hil em`: the virtual engineering model as a process, on a CAN bus or a serial line. Only argparse at import
time: the FSW, the link and python-can come with the command."""
from __future__ import annotations

import argparse
import logging
import sys
import threading
from pathlib import Path
from typing import TYPE_CHECKING

from bridge.commands import node_options
from bridge.interlock import add_arguments as interlock_options

if TYPE_CHECKING:
    from bridge.clock import SimClock
    from bridge.deployment import Deployment

log = logging.getLogger(__name__)


def cmd_em(args: argparse.Namespace) -> int:
    from bridge.clock import SimClock, clock_factory
    from bridge.deployment import Deployment
    from bridge.lifecycle import stop_clock_with, stop_on_signals
    from bridge.node import Node

    if args.session and not args.with_link:
        print("hil em: --session needs --with-link (the raw link is the link node's to log)", file=sys.stderr)
        return 2
    if args.with_link and not args.can:
        print("hil em: --with-link needs --can (both ends of the link on one bus in this process)", file=sys.stderr)
        return 2
    stop = stop_on_signals()
    dep = Deployment.from_args(args)
    # On the bus first (with its clock, so the first heartbeat carries testbed time), then the flight software's
    # imports and set-up: a (re)started EM is seen within 2 s. A bad file still ends it with one line, exit 2.
    with Node(args.name, dep, rig=args.rig, clock=clock_factory(args.fast)) as node:
        clock = node.clock
        stop_clock_with(stop, clock)
        ready = _prepare(args)
        if isinstance(ready, int):
            clock.stop()
            return ready
        computer, transport, ground, can_log, faults = ready
        import fsw_link
        from .node import run_em

        link = fsw_link.Link(transport, clock=clock.now)
        em_clock = clock if isinstance(clock, SimClock) else None
        link_thread = _start_link_node(ground, dep, args, stop, em_clock, can_log) if ground is not None else None
        try:
            n = run_em(computer, node, link, clock, stop, args.duration, "sim" if args.sensors == "sim" else None,
                       faults)
        finally:
            clock.stop()
            link.close()
            stop.set()
            if link_thread is not None:
                link_thread.join(5)
    log.info("virtual EM stopped after %d FSW cycles", n)
    return 0


def _prepare(args: argparse.Namespace) -> tuple | int:
    """The EM's flight computer, its end of the link (and the ground's, with --with-link), the raw link log and the
    rig config's faults, from the command's files; or the exit status 2 after one line naming the bad input."""
    import fsw_link
    from fsw_link.can_log import CanLog, CanLogError, session_log_path
    from rig.config import ConfigError, RigConfig

    from .cbuild import FswBuildError
    from .computer import EmClock, EmComputer
    from .fswparam import FswConfigError, load_fswparam
    from .guidance import load_command_script

    try:
        param = load_fswparam(args.fswparam)
        commands = load_command_script(args.commands, param) if args.commands else []
        rig_cfg = RigConfig.load(args.rig_config)
        em_cfg = rig_cfg.em
        flight = flight_code(args, param, rig_cfg)
    except (FswConfigError, ConfigError, FswBuildError) as exc:
        print(f"hil em: {exc}", file=sys.stderr)
        return 2
    spec = f"can:{args.can}" if args.can else f"serial:{args.serial}"
    if args.can and args.can.split(":")[0] == "virtual" and not args.with_link:
        log.warning("python-can virtual buses join only inside one process: a link node in another process will "
                    "not hear this EM (use --with-link, --serial with a pty, or a socketcan vcan)")
    try:
        can_log = CanLog(session_log_path(args.session)) if args.session else None
    except CanLogError as exc:
        print(f"hil em: --session {args.session}: {exc}", file=sys.stderr)
        return 2
    try:
        transport = fsw_link.open_transport(spec)
        ground = fsw_link.open_transport(spec) if args.with_link else None
    except fsw_link.TransportError as exc:
        print(f"hil em: {exc}", file=sys.stderr)
        return 2
    computer = EmComputer(param, em_cfg, commands, EmClock(args.clock_offset, args.clock_drift_ppm * 1e-6),
                          flight=flight)
    return computer, transport, ground, can_log, rig_cfg.faults


def flight_code(args: argparse.Namespace, param, rig_cfg):
    """The flight code ``--fsw`` / ``--fsw-src`` name: the Python port, or C compiled now unless cached; with
    ``--estimator`` other than the thesis UKF, the port with that estimator as its attitude-determination task."""
    if args.fsw_src is None and args.fsw != "c":
        from .fsw import tsat_gnc

        if args.estimator == "ukf":
            return tsat_gnc
        from functools import partial

        from .estimator_task import EstimatorTask

        log.info("attitude determination: %s (rig/em/estimators.py) instead of the thesis UKF", args.estimator)
        return partial(tsat_gnc, determine=EstimatorTask(args.estimator, param, rig_cfg.em,
                                                         rig_cfg.lamp.distance_m, 0.5 * rig_cfg.body.size_m))
    if args.estimator != "ukf":
        from .fswparam import FswConfigError

        raise FswConfigError(f"--estimator {args.estimator} runs in the Python port only: the compiled flight code "
                             f"is the listing's TRIAD + UKF (drop --fsw c / --fsw-src, or --estimator ukf)")
    from .flight_c import LISTING_SRC, CFlight

    cf = CFlight(param, args.fsw_src or LISTING_SRC)
    log.info("flight code: C from %s", cf.src)
    return cf.tsat_gnc


def fsw_metadata(em_args: list[str]) -> dict[str, str]:
    """The recording's ``fsw`` metadata record for a virtual EM started with ``em_args``: which flight code runs
    and which departures from the listing are in force (sessions/recorder.py writes it)."""
    from .fswparam import FswConfigError, load_fswparam

    ap = argparse.ArgumentParser(exit_on_error=False)
    register(ap.add_subparsers())
    try:
        args = ap.parse_args(["em", "--can", "virtual:meta", *em_args])
        param = load_fswparam(args.fswparam)
    except (argparse.ArgumentError, FswConfigError, SystemExit) as exc:
        return {"error": f"EM arguments not understood: {exc}"}
    code = f"c:{args.fsw_src}" if args.fsw_src else ("c:rig/em/c (thesis listings)" if args.fsw == "c" else "python")
    return {"code": code, "fswparam": args.fswparam or "defaults", "estimator": args.estimator,
            "departures": ",".join(sorted(param.fixes)) or "none (the Appendix A listing)"}


def _start_link_node(transport, dep: Deployment, args: argparse.Namespace, stop,
                     em_clock: SimClock | None, can_log=None) -> threading.Thread:
    """The testbed's end of the link (fsw_link.LinkNode, telemetry tagged ``sim``) in this process, on the same
    python-can bus: the embedded testbed's way of reaching a virtual bus, which spans one process only. In fast
    mode it reads the EM's clock (it stamps each record at the instant the EM sent it) and accounts for the EM's
    records in its delivery ledger, so the clock master waits for them too."""
    from bridge.clock import SimClock, WallClock
    from bridge.node import Node
    from fsw_link.node import LinkNode

    ready = threading.Event()

    def run() -> None:
        def own_clock(n: Node):
            return SimClock(n, participant=False, source=em_clock) if em_clock else WallClock(n)

        node = Node(args.link_name, dep, rig=args.rig, clock=own_clock)
        clock = node.clock
        link_node = LinkNode(node, transport, source="sim", ledger_peer=args.name if em_clock else None,
                             can_log=can_log, fresh_s=args.fresh_s)
        node.start()
        ready.set()
        try:
            link_node.run(stop)
        finally:
            clock.stop()
            node.close()  # unsubscribe before the bus closes, or a late injection hits a closed bus
            link_node.close()

    th = threading.Thread(target=run, name="em-link-node", daemon=True)
    th.start()
    # The EM starts cycling only once its telemetry has a reader: in fast mode a second of start-up is a minute
    # of testbed time, and telemetry stamped that late would mislead the link's clock estimate.
    ready.wait(10.0)
    return th


def register(sub: argparse._SubParsersAction) -> None:
    from .estimator_names import ESTIMATORS  # not .estimators: numpy before the first heartbeat

    p = sub.add_parser("em", help="run the virtual EM (thesis FSW port) behind the EM link",
                       description="The virtual engineering model: the thesis's flight software (rig/em) reading the "
                                   "rig's sensors over the bus and speaking the EM link's dictionary.")
    wire = p.add_mutually_exclusive_group(required=True)
    wire.add_argument("--can", metavar="IFACE[:CHANNEL]",
                      help="python-can bus, e.g. virtual:tsat (same process only) or socketcan:vcan0")
    wire.add_argument("--serial", metavar="PORT", help="serial line or pty, e.g. /dev/pts/5")
    p.add_argument("--fswparam", metavar="TOML", help="FSW parameters over the defaults of rig/em/fswparam.toml")
    p.add_argument("--fsw", choices=("python", "c"), default="python",
                   help="flight code: the Python port (default; has the fswparam departures) or the thesis listings "
                        "in C (rig/em/c), compiled by the system C compiler on first use")
    p.add_argument("--fsw-src", metavar="DIR", type=Path,
                   help="run the lab's own flight C sources from DIR (with its fswstate.h); implies --fsw c")
    p.add_argument("--estimator", choices=ESTIMATORS, default="ukf",
                   help="attitude determination: the thesis UKF of the Appendix A code (default), or a gyro-driven "
                        "filter of rig/em/estimators.py flown live: dmr (6.1.4, photodiode model, gyro bias) or mekf "
                        "(the textbook MEKF on the FSW's TRIAD); Python port only")
    p.add_argument("--commands", metavar="FILE", help="ground-command script (.toml) or thesis fswcmd table")
    p.add_argument("--rig-config", metavar="TOML", help="rig config whose [em] names the fitted panels")
    p.add_argument("--clock-offset", type=float, default=0.0, metavar="S", help="EM clock offset from testbed time")
    p.add_argument("--clock-drift-ppm", type=float, default=0.0, metavar="PPM", help="EM clock rate error")
    p.add_argument("--sensors", choices=("selected", "sim"), default="selected",
                   help="read the routed sensor keys (default) or the truth simulator's sim/ keys directly")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds of testbed time")
    p.add_argument("--with-link", action="store_true",
                   help="also run the link node (fsw_link) in this process, on the other end of the --can bus")
    node_options(p, "em", fast_help="fast mode: follow the published sim clock in lockstep")
    p.add_argument("--link-name", default="link", help="node name of the --with-link link node (default link)")
    p.add_argument("--session", metavar="FILE.mcap", help="with --with-link: the raw link to FILE.can.log beside this "
                                                           "session recording (the testbed passes it)")
    interlock_options(p, judge=False)  # the --with-link link's gate
    p.set_defaults(func=cmd_em)
