"""`hil link`: the EM link as a node on the bridge, live or from a CAN log. Only argparse at import time: cantools
and python-can come with the command."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bridge.commands import node_options
from bridge.interlock import add_arguments as interlock_options
from bridge.errors import InputError
from bridge.operator_cli import operator_options, send_once


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("link", help="run the EM link: telemetry onto the bus, ground commands and injections to the EM",
                       description="Bridge the EM's CAN or serial link and the testbed bus, or play a CAN log onto it "
                                   "(see fsw_link/README.md).")
    wire = p.add_mutually_exclusive_group(required=True)
    wire.add_argument("--can", metavar="INTERFACE[:CHANNEL]",
                      help="a python-can interface, e.g. socketcan:can0, slcan:/dev/ttyACM0@115200, "
                           "pcan:PCAN_USBBUS1?bitrate=500000")
    wire.add_argument("--serial", metavar="PORT", help="a serial port with the COBS+CRC framing, e.g. /dev/ttyUSB0")
    wire.add_argument("--replay", metavar="FILE", type=Path,
                      help="play a CAN log (candump .log, .blf, .asc, ...) through the link, then exit")
    p.add_argument("--baud", type=int, help="serial baud rate (default: fsw_link.transport.DEFAULT_BAUD)")
    p.add_argument("--speed", type=float, default=1.0,
                   help="with --replay: times the log's pace, 0 = as fast as possible (default 1)")
    p.add_argument("--can-log", metavar="FILE", type=Path,
                   help="also write the raw link to this CAN log (format by suffix: .log candump, .blf, .asc)")
    p.add_argument("--session", metavar="FILE.mcap", type=Path,
                   help="write the raw link beside this session recording, to FILE.can.log (the testbed passes it)")
    interlock_options(p, judge=False)
    p.add_argument("--no-session-logs", action="store_true",
                   help="do not write <session>.can.log beside the sessions the session manager records")
    p.add_argument("--dbc", type=Path, help="link dictionary (default fsw_link/tsat.dbc)")
    p.add_argument("--map", type=Path, help="dictionary-to-message map (default fsw_link/bridge_map.toml)")
    p.add_argument("--source", choices=("hw", "sim", "replay"),
                   help="source tag of the published telemetry: hw for the EM, sim for a virtual EM, replay for a "
                        "CAN log (default hw, or replay with --replay)")
    node_options(p, "link", fast_help="stamp telemetry with the published fast-mode clock (follows it, never "
                                      "holds it back); a replay stamps with its own clock")
    p.set_defaults(func=cmd_link)

    p = sub.add_parser("ground", help="send the EM one ground command, a row of the thesis's fswcmd table (A.7.2); "
                                      "THRUSTLEVEL above 0 or CONTROL on is hazardous: needs --yes")
    p.add_argument("ground_command", metavar="COMMAND",
                   help="a command of the link dictionary (THRUSTLEVEL, ATT_QUAT, BODY_RATES, CONTROL, ESTIMATOR)")
    p.add_argument("int_arg", nargs="?", type=int, default=0, help="its integer argument (thruster, switch; default 0)")
    p.add_argument("args", nargs="*", type=float, metavar="ARG", help="up to 4 double arguments (level, quaternion, "
                                                                      "rates; the rest 0)")
    p.add_argument("--at", type=float, default=0.0, metavar="S", help="FSW time to execute at (default 0: at once)")
    p.add_argument("--dbc", type=Path, help="link dictionary (default fsw_link/tsat.dbc)")
    p.add_argument("--map", type=Path, help="dictionary-to-message map, with the hazardous commands "
                                            "(default fsw_link/bridge_map.toml)")
    operator_options(p, "operator")
    p.set_defaults(func=cmd_ground)


def cmd_ground(args: argparse.Namespace) -> int:
    """One GroundCommand on em/cmd, checked against the dictionary, asked for when hazardous, logged."""
    from bridge import messages as m
    from bridge.hazards import Hazards
    from fsw_link.bridge_map import DOUBLE_ARGS, BridgeMap
    from fsw_link.dictionary import Dictionary

    bridge_map = BridgeMap.load(args.map, Dictionary.load(args.dbc))  # a MapError or DictionaryError: one line
    if args.ground_command not in bridge_map.command_numbers:
        raise InputError(f"command {args.ground_command!r}", "not in the link dictionary",
                         f"give one of {', '.join(bridge_map.command_numbers)}")
    if len(args.args) > DOUBLE_ARGS or not -(1 << 15) <= args.int_arg < 1 << 15 or args.at < 0.0:
        raise InputError(args.ground_command, f"takes an integer argument of 16 bits, at most {DOUBLE_ARGS} double "
                         "arguments and --at >= 0", "see hil ground --help")
    doubles = tuple([*args.args, *[0.0] * (DOUBLE_ARGS - len(args.args))])
    def build(t: float, who: str) -> m.GroundCommand:
        return m.GroundCommand(t=t, source="sim", t_exec=args.at, command=args.ground_command, int_arg=args.int_arg,
                               args=doubles, operator=who)

    return send_once(args, lambda k: k.em_cmd, build, Hazards.load(extra=bridge_map.hazards), "hil ground")


def cmd_link(args: argparse.Namespace) -> int:
    from bridge.clock import clock_factory
    from bridge.deployment import Deployment
    from bridge.lifecycle import stop_on_signals
    from bridge.peers import JOIN_TIMEOUT_S, wait_for_subscribers
    from bridge.node import Node
    from fsw_link.bridge_map import BridgeMap, MapError
    from fsw_link.can_log import CanLog, CanLogError, session_log_path
    from fsw_link.dictionary import Dictionary, DictionaryError
    from fsw_link.node import LinkNode
    from fsw_link.transport import DEFAULT_BAUD, ReplayBus, TransportError, open_transport

    spec = (f"can:{args.can}" if args.can else f"serial:{args.serial}?baudrate={args.baud or DEFAULT_BAUD}"
            if args.serial else f"replay:{args.replay}")
    stop = stop_on_signals()
    transport = None
    try:
        if args.replay and args.fast:
            raise TransportError("--replay stamps with the log's own clock: leave out --fast")
        bridge_map = BridgeMap.load(args.map, Dictionary.load(args.dbc))
        transport = (ReplayBus(args.replay, speed=args.speed, finished=stop) if args.replay
                     else open_transport(spec))
        if args.can_log and args.session:
            raise CanLogError("give --can-log FILE or --session FILE.mcap, not both")
        log_path = args.can_log or (session_log_path(args.session) if args.session else None)
        can_log = CanLog(log_path) if log_path else None
    except (DictionaryError, MapError, TransportError, CanLogError) as exc:
        if transport is not None:
            transport.shutdown()
        print(f"hil link: {exc}", file=sys.stderr)
        return 2
    source = args.source or ("replay" if args.replay else "hw")
    replaying = isinstance(transport, ReplayBus)
    # testbed time follows the replay's clock, or is the node's own (which the link stamps with)
    own_clock = (lambda n: transport) if replaying else clock_factory(args.fast, participant=False)
    with Node(args.name, Deployment.from_args(args), rig=args.rig, clock=own_clock) as node:
        clock = None if replaying else node.clock
        if replaying:
            telemetry = [node.keys.em_telemetry(tm.name) for tm in bridge_map.telemetry]
            if not wait_for_subscribers(node, telemetry, JOIN_TIMEOUT_S):  # flat out, the first would go unheard
                print(f"hil link: nobody subscribed to the EM telemetry within {JOIN_TIMEOUT_S:g} s; replaying anyway",
                      file=sys.stderr)
        link_node = LinkNode(node, transport, bridge_map, source, can_log=can_log,
                             session_logs=not args.no_session_logs,
                             reopen=None if args.replay else lambda stats: open_transport(spec, stats),
                             fresh_s=args.fresh_s)
        node.start()
        print(f"hil link: {spec} <-> {node.keys.em_telemetry('*')}, {node.keys.em_cmd}, {node.keys.em_injections}",
              flush=True)
        try:
            link_node.run(stop)
        finally:
            if clock is not None:
                clock.stop()
            link_node.close()
            if isinstance(transport, ReplayBus):
                _report_replay(node, transport, link_node)
    return 0


def _report_replay(node, bus, link_node) -> None:
    """One line and one event: what the log held, and where its bad lines are."""
    stats = link_node.link.stats
    text = (f"replayed {bus.frames_replayed} frames of {bus.path} ({stats.records_published} records, "
            f"{stats.bad_log_lines} bad lines, {stats.unknown_ids} unknown ids, {stats.out_of_sequence} out of "
            f"sequence; {bus.frames_sent_skipped} frames the testbed sent skipped)")
    node.event("warning" if stats.bad_log_lines else "info", "link_replay_finished", text,
               frames=bus.frames_replayed, frames_sent_skipped=bus.frames_sent_skipped, **stats.as_dict(),
               bad_lines=bus.bad_lines)
    print(f"hil link: {text}", flush=True)
    for line in bus.bad_lines:
        print(f"hil link: bad line {line}", file=sys.stderr)
