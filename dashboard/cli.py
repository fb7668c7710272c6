"""`hil dashboard`: the web dashboard as a node (started by `hil demo`, or alone to watch a running testbed)."""

from __future__ import annotations

import argparse
import sys

from bridge.commands import node_options
from bridge.deployment import Deployment
from bridge.lifecycle import stop_on_signals
from dashboard.config import ConfigError, load_config


def cmd_dashboard(args: argparse.Namespace) -> int:
    from dashboard.app import Dashboard  # viser and OpenCV only for this command

    from bridge.em_model import EMConfig
    from bridge.tables import ConfigError as EMConfigError

    try:
        cfg = load_config(args.config, EMConfig.load(args.rig_config))
    except (ConfigError, EMConfigError) as exc:
        print(f"hil dashboard: {exc}", file=sys.stderr)
        return 2
    stop = stop_on_signals()
    with Dashboard(cfg, Deployment.from_args(args), rig=args.rig, host=args.host, port=args.port,
                   token=args.token, name=args.name, fast=args.fast) as dash:
        print(f"dashboard: {dash.url}", flush=True)
        wanted = cfg.port if args.port is None else args.port
        if wanted and dash.port != wanted:
            print(f"dashboard: port {wanted} was taken; serving on {dash.port} instead", flush=True)
        if dash.access.required:
            shown = "(as given with --token)" if args.token else dash.access.token
            print(f"dashboard: listening on {dash.host}: commands need the operator token {shown}", flush=True)
        stop.wait()
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("dashboard", help="the web dashboard (viser): live 3D view, plots, status and controls",
                       description="Serves the dashboard and prints its URL. Listens on 127.0.0.1 unless --host "
                                   "says otherwise; on any other address every command needs the operator token.")
    p.add_argument("--host", help="address to listen on (default from the config: 127.0.0.1)")
    p.add_argument("--port", type=int, help="port (default from the config: 8080; the next free one if taken)")
    p.add_argument("--token", help="operator token (made up and printed if listening beyond loopback without one)")
    p.add_argument("--config", help="dashboard TOML overriding dashboard/dashboard.toml")
    p.add_argument("--rig-config", help="rig config whose [em] table is the EM model drawn (its thrusters)")
    node_options(p, "dashboard", fast_help="fast mode: stamp operator commands with the published sim clock")
    p.set_defaults(func=cmd_dashboard)
