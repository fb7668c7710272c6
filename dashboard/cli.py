"""`hil dashboard` and `hil foxglove`: the web dashboard and the Foxglove live server as nodes (started by
`hil demo`, or alone to watch a running testbed)."""

from __future__ import annotations

import argparse
import sys

from bridge.commands import node_options
from bridge.deployment import Deployment
from bridge.lifecycle import stop_on_signals
from dashboard.config import ConfigError, load_config


def cmd_dashboard(args: argparse.Namespace) -> int:
    from dashboard.access import TOKEN_ENV, given_token, save_token
    from dashboard.app import Dashboard  # viser and OpenCV only for this command

    from bridge.em_model import EMConfig
    from bridge.tables import ConfigError as EMConfigError

    try:
        cfg = load_config(args.config, EMConfig.load(args.rig_config))
    except (ConfigError, EMConfigError) as exc:
        print(f"hil dashboard: {exc}", file=sys.stderr)
        return 2
    token = given_token(args.token_file)
    stop = stop_on_signals()
    with Dashboard(cfg, Deployment.from_args(args), rig=args.rig, host=args.host, port=args.port,
                   token=token, name=args.name, fast=args.fast) as dash:
        print(f"dashboard: {dash.url}", flush=True)
        wanted = cfg.port if args.port is None else args.port
        if wanted and dash.port != wanted:
            print(f"dashboard: port {wanted} was taken; serving on {dash.port} instead", flush=True)
        made_up = save_token(dash.access.token) if dash.access.required and token is None else None
        if dash.access.required:
            if made_up is not None:
                shown = f"in {made_up} (readable by you only)"
            else:
                shown = f"from {args.token_file}" if args.token_file else f"from ${TOKEN_ENV}"
            print(f"dashboard: listening on {dash.host}: commands need the operator token {shown}", flush=True)
        try:
            stop.wait()
        finally:
            if made_up is not None:  # the token dies with this dashboard
                made_up.unlink(missing_ok=True)
    return 0


def cmd_foxglove(args: argparse.Namespace) -> int:
    from bridge.clock import clock_factory
    from bridge.node import Node
    from dashboard.foxglove_live import FoxgloveLive  # the Foxglove SDK only for this command

    stop = stop_on_signals()
    with Node(args.name, Deployment.from_args(args), rig=args.rig,  # its events and heartbeats: testbed time
              clock=clock_factory(args.fast, participant=False)) as node:
        try:
            live = FoxgloveLive(node, host=args.host, port=args.port)
        except RuntimeError as exc:  # the SDK's bind error (port taken, address not ours)
            print(f"hil foxglove: cannot serve on {args.host}:{args.port}: {exc}; choose another --port",
                  file=sys.stderr)
            return 2
        node.start()
        print(f"foxglove: ws://{args.host}:{live.port}", flush=True)
        print(f"foxglove: open it in the app with Open connection > Foxglove WebSocket, or {live.server.app_url()}",
              flush=True)
        stop.wait()
        live.close()
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("dashboard", help="the web dashboard (viser): live 3D view, plots, status and controls",
                       description="Serves the dashboard and prints its URL. Listens on 127.0.0.1 unless --host "
                                   "says otherwise; on any other address every command needs the operator token.")
    p.add_argument("--host", help="address to listen on (default from the config: 127.0.0.1)")
    p.add_argument("--port", type=int, help="port (default from the config: 8080; the next free one if taken)")
    p.add_argument("--token-file", metavar="FILE",
                   help="file holding the operator token, readable by its owner only (default: $HIL_DASHBOARD_TOKEN; "
                        "beyond loopback without one, a token is made up and written to a new 0600 file)")
    p.add_argument("--config", help="dashboard TOML overriding dashboard/dashboard.toml")
    p.add_argument("--rig-config", help="rig config whose [em] table is the EM model drawn (its thrusters)")
    node_options(p, "dashboard", fast_help="fast mode: stamp operator commands with the published sim clock")
    p.set_defaults(func=cmd_dashboard)

    p = sub.add_parser("foxglove", help="serve the live bus to Foxglove / Lichtblick (Foxglove WebSocket protocol)",
                       description="Every testbed topic with its JSON Schema, plus Foxglove views (frame transforms "
                                   "of truth and estimate, camera images, the event log, the estimate errors). "
                                   "Watch only: apps cannot publish. Layout: dashboard/foxglove-layout.json.")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8765, help="port (default 8765, Foxglove's)")
    node_options(p, "foxglove")
    p.set_defaults(func=cmd_foxglove)
