"""`hil dashboard`: the web dashboard as a node (started by `hil demo`, or alone to watch a running testbed)."""

from __future__ import annotations

import argparse
import sys

from bridge.deployment import Deployment
from bridge.lifecycle import stop_on_signals
from dashboard.config import ConfigError, load_config


def cmd_dashboard(args: argparse.Namespace) -> int:
    from dashboard.access import TOKEN_ENV, given_token, save_token
    from dashboard.app import Dashboard  # viser and OpenCV only for this command

    try:
        cfg = load_config(args.config)
    except ConfigError as exc:
        print(f"hil dashboard: {exc}", file=sys.stderr)
        return 2
    token = given_token(args.token_file)
    stop = stop_on_signals()
    with Dashboard(cfg, Deployment.from_args(args), rig=args.rig, host=args.host, port=args.port,
                   token=token, name=args.name) as dash:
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
    p.add_argument("--name", default="dashboard", help="node name on the bus (default dashboard)")
    p.set_defaults(func=cmd_dashboard)
