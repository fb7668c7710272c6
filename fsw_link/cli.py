"""`hil link`: the EM link as a node on the bridge. Only argparse at import time: cantools and python-can come
with the command."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bridge.commands import node_options


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("link", help="run the EM link: telemetry onto the bus, ground commands and injections to the EM",
                       description="Bridge the EM's CAN or serial link and the testbed bus (see fsw_link/README.md).")
    wire = p.add_mutually_exclusive_group(required=True)
    wire.add_argument("--can", metavar="INTERFACE[:CHANNEL]",
                      help="a python-can interface, e.g. socketcan:can0, slcan:/dev/ttyACM0@115200, "
                           "pcan:PCAN_USBBUS1?bitrate=500000")
    wire.add_argument("--serial", metavar="PORT", help="a serial port with the COBS+CRC framing, e.g. /dev/ttyUSB0")
    p.add_argument("--baud", type=int, help="serial baud rate (default: fsw_link.transport.DEFAULT_BAUD)")
    p.add_argument("--dbc", type=Path, help="link dictionary (default fsw_link/tsat.dbc)")
    p.add_argument("--map", type=Path, help="dictionary-to-message map (default fsw_link/bridge_map.toml)")
    p.add_argument("--source", choices=("hw", "sim"), default="hw",
                   help="source tag of the published telemetry: hw for the EM, sim for a virtual EM (default hw)")
    node_options(p, "link", fast_help="stamp telemetry with the published fast-mode clock (follows it, never "
                                      "holds it back)")
    p.set_defaults(func=cmd_link)


def cmd_link(args: argparse.Namespace) -> int:
    from bridge.clock import make_clock
    from bridge.deployment import Deployment
    from bridge.lifecycle import stop_on_signals
    from bridge.node import Node
    from fsw_link.bridge_map import BridgeMap, MapError
    from fsw_link.dictionary import Dictionary, DictionaryError
    from fsw_link.node import LinkNode
    from fsw_link.transport import DEFAULT_BAUD, TransportError, open_transport

    spec = f"can:{args.can}" if args.can else f"serial:{args.serial}?baudrate={args.baud or DEFAULT_BAUD}"
    try:
        bridge_map = BridgeMap.load(args.map, Dictionary.load(args.dbc))
        transport = open_transport(spec)
    except (DictionaryError, MapError, TransportError) as exc:
        print(f"hil link: {exc}", file=sys.stderr)
        return 2
    stop = stop_on_signals()
    with Node(args.name, Deployment.from_args(args), rig=args.rig) as node:
        clock = make_clock(node, args.fast, participant=False)  # sets node.now, which the link stamps with
        link_node = LinkNode(node, transport, bridge_map, args.source,
                             reopen=lambda stats: open_transport(spec, stats))
        print(f"hil link: {spec} <-> {node.keys.em_telemetry('*')}, {node.keys.em_cmd}, {node.keys.em_inject}",
              flush=True)
        try:
            link_node.run(stop)
        finally:
            clock.stop()
            link_node.close()
    return 0
