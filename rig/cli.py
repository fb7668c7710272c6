"""`hil rig ...`: run the rig truth simulator node; `render-clip` writes a synthetic camera clip (rig.camera_clip).
Only argparse at import time: the simulator and OpenCV are imported when their command runs."""
from __future__ import annotations

import argparse
import dataclasses
import logging
import sys

from bridge.commands import node_options
from bridge.interlock import add_arguments as interlock_options

log = logging.getLogger(__name__)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("rig", help="the rig truth simulator (dynamics, lamp, sensors, thrusters, camera)")
    rig_sub = p.add_subparsers(dest="rig_command", required=True, metavar="RIG_COMMAND")
    run = rig_sub.add_parser("run", help="run the rig node: truth and simulated sensors on the bus")
    node_options(run, "rig", fast_help="fast mode: the rig is the sim-clock master")
    run.add_argument("--seed", type=int, default=None, help="random seed (default: the config's sim.seed)")
    run.add_argument("--config", default=None, help="rig TOML file (default: built-in EM defaults)")
    run.add_argument("--duration", type=float, default=None, help="stop after S testbed seconds (default: run on)")
    run.add_argument("--participants", default="",
                     help="fast mode: comma-separated node names the clock waits for from t = 0")
    run.add_argument("--members", default="",
                     help="fast mode: comma-separated forwarding nodes (router, link, vision) whose delivery "
                          "ledgers the clock checks; they must be up before t = 0")
    run.add_argument("--frame-chain", default="",
                     help="fast mode: comma-separated members that must have handled a camera frame before the "
                          "next (the encoder and the router; default: every node)")
    run.add_argument("--no-camera", action="store_true", help="publish no camera frames even if configured")
    run.add_argument("--camera", action="store_true",
                     help="turn the synthetic camera on (the config's [camera] table, or its defaults)")
    run.add_argument("--camera-fps", type=float, help="synthetic camera frame rate (overrides the config)")
    run.add_argument("--emulate-em", action="store_true",
                     help="also publish the EM's fitted sensors, with their faults, on the hw/ keys (virtual EM)")
    interlock_options(run, judge=False)
    run.set_defaults(func=cmd_run)

    p = rig_sub.add_parser("render-clip", help="render a synthetic camera clip plus a ground-truth CSV (OUT.csv)")
    p.add_argument("out", help="output video, e.g. clip.avi; the truth goes to the same name with .csv")
    p.add_argument("--scenario", required=True, help="what the clip shows: static, spin10, spin45, ... "
                                                     "(rig/camera_clip.py; a wrong name lists them)")
    p.add_argument("--codec", default="ffv1", help="ffv1 (lossless, default), huffyuv or mjpg")
    p.add_argument("--duration", type=float, default=3.0, help="seconds (default 3)")
    p.add_argument("--size", default=None, help="WIDTHxHEIGHT, e.g. 320x240 (default from the camera config)")
    p.add_argument("--fps", type=float, default=None, help="frame rate (default from the camera config)")
    p.add_argument("--camera-config", default=None, help="TOML file with a [camera] table of CameraConfig keys")
    p.set_defaults(func=cmd_render_clip)


def cmd_render_clip(args: argparse.Namespace) -> int:
    from rig.camera_clip import render_clip_command

    return render_clip_command(args)


def cmd_run(args: argparse.Namespace) -> int:
    from bridge.clock import SimClockMaster
    from bridge.deployment import Deployment
    from bridge.interlock import InterlockConfig
    from bridge.lifecycle import stop_on_signals
    from bridge.node import Node

    try:
        interlock = InterlockConfig.from_args(args)
    except ValueError as e:
        print(f"hil rig run: {e}", file=sys.stderr)
        return 2
    stop = stop_on_signals()
    participants = tuple(p for p in args.participants.split(",") if p)
    members = tuple(p for p in args.members.split(",") if p)
    # Fast mode: the clock master from the start, so even the first heartbeat carries testbed time.
    master = (lambda n: SimClockMaster(n, participants, t0=0.0, members=members)) if args.fast else None
    # On the bus first, then the simulator's imports and set-up: the first heartbeat is out within the 2 s a
    # (re)started node has to be seen (a bad config still ends the node with one line, exit 2).
    with Node(args.name, Deployment.from_args(args), rig=args.rig, clock=master) as node:
        from rig.config import ConfigError, RigConfig
        from rig.node import RigNode

        try:
            cfg = RigConfig.load(args.config)
        except ConfigError as e:
            print(f"hil rig run: {e}", file=sys.stderr)
            return 2
        if args.camera or args.camera_fps:
            camera = dict(cfg.camera or {})
            if args.camera_fps:
                camera["fps"] = args.camera_fps
            cfg = dataclasses.replace(cfg, camera=camera)
        try:
            rig = RigNode(node, cfg, seed=args.seed, fast=args.fast, camera=not args.no_camera,
                          emulate_em=args.emulate_em, fresh_s=interlock.fresh_s,
                          frame_chain=tuple(n for n in args.frame_chain.split(",") if n))
        except ValueError as e:     # a bad [camera] table
            print(f"hil rig run: {e}", file=sys.stderr)
            return 2
        mode = "fast" if args.fast else "real-time"
        log.info("rig %s running in %s mode, seed %d, config %s", args.rig, mode, rig.sim.seed, cfg.source)
        stats = rig.run(args.duration, stop)
    log.info("rig stopped at t = %.2f s: %d steps, %d missed deadlines, %d ledger rounds, %d puts (%d batches)",
             rig.sim.t, stats.steps, stats.missed, stats.ledger_rounds, node.counters["puts"],
             node.counters["batches_out"])
    return 0
