"""`hil chamber gauge`: the vacuum gauge controller as a node; `hil chamber sim-gauge`: a simulated controller on a
pty, for running the hardware path without the hardware; `hil chamber override` (bridge/operator_cli.py). Only
argparse at import time."""

from __future__ import annotations

import argparse
import sys

from bridge.commands import node_options, within
from bridge.operator_cli import add_override


_positive = within(0.0, 3600.0, "s")


def cmd_gauge(args: argparse.Namespace) -> int:
    from bridge.deployment import Deployment
    from bridge.lifecycle import stop_on_signals
    from bridge.node import Node
    from rig.gauge.node import GaugeNode
    from rig.gauge.tpg import TpgGauge, open_serial

    try:
        port = open_serial(args.port, args.baud)
    except (OSError, ValueError) as exc:  # pyserial's SerialException is an OSError
        print(f"hil chamber gauge: --port {args.port}: cannot open it ({exc}); give the gauge controller's serial "
              "port", file=sys.stderr)
        return 2
    stop = stop_on_signals()
    with Node(args.name, Deployment.from_args(args), rig=args.rig) as node:
        gauge = GaugeNode(node, TpgGauge(port, channel=args.channel, timeout_s=args.timeout_s), args.gauge_name,
                          args.poll_s, reopen=lambda: open_serial(args.port, args.baud))
        print(f"hil chamber gauge: {args.port} (channel {args.channel}) -> {node.keys.pressure('hw')}", flush=True)
        gauge.run(stop)
    port.close()
    return 0


def cmd_sim_gauge(args: argparse.Namespace) -> int:
    from bridge import messages as m
    from bridge.deployment import Deployment
    from bridge.lifecycle import stop_on_signals
    from bridge.node import Node
    from rig.gauge.sim_gauge import SimulatedGauge

    stop = stop_on_signals()
    latest = [args.pressure_pa]
    with SimulatedGauge(lambda: latest[0], unit=args.unit) as device:
        print(f"hil chamber sim-gauge: a TPG 26x on {device.path} (open it with `hil chamber gauge --port "
              f"{device.path}`)", flush=True)
        if not args.follow:
            stop.wait()
            return 0
        with Node(args.name, Deployment.from_args(args), rig=args.rig) as node:
            def follow(msg: m.ChamberPressure, _key: str) -> None:
                if msg.pressure_pa is not None:
                    latest[0] = msg.pressure_pa
            node.subscribe(node.keys.pressure("sim"), follow, m.ChamberPressure)
            stop.wait()
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("chamber", help="the vacuum chamber's gauge controller (Pfeiffer TPG 26x/36x) on the bus")
    cs = p.add_subparsers(dest="chamber_command", required=True, metavar="CHAMBER_COMMAND")
    g = cs.add_parser("gauge", help="poll a TPG 26x/36x controller and publish its pressure on hw/chamber/pressure")
    node_options(g, "gauge")
    g.add_argument("--port", required=True, help="the controller's serial port, e.g. /dev/ttyUSB1 (9600 8N1)")
    g.add_argument("--baud", type=int, default=9600, choices=(1200, 2400, 4800, 9600, 19200, 38400, 57600, 115200),
                   help="baud rate (the controller's factory setting: 9600)")
    g.add_argument("--channel", type=int, default=1, choices=range(1, 7), metavar="1..6",
                   help="measurement channel, PRx (default 1)")
    g.add_argument("--poll-s", type=_positive, default=0.1, help="seconds between readings (default 0.1)")
    g.add_argument("--timeout-s", type=_positive, default=0.5, help="reply timeout, s (default 0.5)")
    g.add_argument("--gauge-name", default="tpg", help="the gauge's name in its messages (default tpg)")
    g.set_defaults(func=cmd_gauge)

    s = cs.add_parser("sim-gauge", help="a simulated TPG 26x on a pty (prints its path), for `hil chamber gauge`")
    node_options(s, "sim-gauge")
    s.add_argument("--pressure-pa", type=within(0.0, 2.0e5), default=1.0e-3,
                   help="the pressure it reads (default 1e-3 Pa)")
    s.add_argument("--unit", type=int, default=0, choices=(0, 1, 2), help="its unit: 0 mbar (default), 1 Torr, 2 Pa")
    s.add_argument("--follow", action="store_true",
                   help="read the simulated chamber's pressure (sim/chamber/pressure) instead of --pressure-pa")
    s.set_defaults(func=cmd_sim_gauge)
    add_override(cs)
