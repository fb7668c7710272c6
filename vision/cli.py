"""`hil vision calibrate | track | run`. Only argparse at import time: OpenCV comes with the command that runs."""

from __future__ import annotations

import argparse
import sys
import logging
from typing import TYPE_CHECKING

from bridge.commands import node_options

if TYPE_CHECKING:
    from vision.calibration import Calibration

log = logging.getLogger(__name__)
SOURCE_HELP = ("camera index (0) or /dev/videoN, a video file, a folder of images, or a GStreamer pipeline "
               "(contains '!')")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("vision", help="the camera angle encoder (colour-dot tracking)")
    vsub = p.add_subparsers(dest="vision_command", required=True, metavar="COMMAND")

    c = vsub.add_parser("calibrate", help="learn pattern, rotation centre and dot look from a still or a slow spin")
    c.add_argument("source", help=SOURCE_HELP)
    c.add_argument("-o", "--out", default="vision_calibration.toml", help="calibration file to write")
    c.add_argument("--frames", type=int, default=900, help="use at most this many frames (default 900)")
    c.add_argument("--sbf-sign", type=int, choices=(-1, 1), default=-1,
                   help="SBF-Z angle = sign * camera angle + zero (default -1: the camera looks up)")
    c.add_argument("--sbf-zero-deg", type=float, default=0.0, help="SBF-Z angle at camera angle 0")
    c.add_argument("--fps", type=float, default=30.0, help="frame rate of an image folder")
    c.set_defaults(func=_calibrate)

    t = vsub.add_parser("track", help="track footage offline to a CSV (frame_index,t_seconds,angle_deg,quality,dots)")
    t.add_argument("source", help=SOURCE_HELP)
    t.add_argument("--csv", required=True, help="output CSV; angle_deg is empty where the encoder is lost")
    t.add_argument("--calibration", help="calibration file (default: self-calibrate from the footage)")
    t.add_argument("--fps", type=float, default=30.0, help="frame rate of an image folder")
    t.set_defaults(func=_track)

    r = vsub.add_parser("run", help="the encoder node: angle messages at the camera rate, annotated JPEGs")
    node_options(r, "vision")
    r.add_argument("--source", default="bus", help=f"'bus' (camera/frame topic, default) or {SOURCE_HELP}")
    r.add_argument("--calibration", help="calibration file (default: self-calibrate)")
    r.add_argument("--jpeg-hz", type=float, default=5.0, help="annotated JPEG rate (default 5 Hz, 0: none)")
    r.set_defaults(func=_run)


def _load_calibration(path: str | None) -> Calibration | None:
    from vision.calibration import Calibration

    return Calibration.load(path) if path else None


def _calibrate(args: argparse.Namespace) -> int:
    from vision.offline import calibrate
    from vision.sources import SourceError, open_source

    try:
        with open_source(args.source, fps=args.fps) as source:
            cal, summary = calibrate(source, args.frames, args.sbf_sign, args.sbf_zero_deg)
    except (SourceError, ValueError) as exc:
        print(f"hil vision calibrate: {exc}", file=sys.stderr)
        return 2
    cal.save(args.out)
    centre = f"({cal.centre_px[0]:.2f}, {cal.centre_px[1]:.2f}) px" if cal.centre_px else "not found (no rotation)"
    print(f"{summary}\nwrote {args.out}: {len(cal.dots)} dots, dot area {cal.dot_area_px:.1f} px, "
          f"rotation centre {centre}")
    return 0


def _track(args: argparse.Namespace) -> int:
    from vision.offline import track_to_csv
    from vision.sources import SourceError, open_source

    try:
        cal = _load_calibration(args.calibration)
        with open_source(args.source, fps=args.fps) as source:
            summary = track_to_csv(source, args.csv, cal)
    except (SourceError, ValueError, OSError) as exc:
        print(f"hil vision track: {exc}", file=sys.stderr)
        return 2
    print(f"{summary}\nwrote {args.csv}")
    return 0


def _run(args: argparse.Namespace) -> int:
    from bridge.clock import make_clock
    from bridge.deployment import Deployment
    from bridge.lifecycle import stop_on_signals
    from bridge.node import Node
    from vision.node import EncoderNode, FastModePacer, bus_source
    from vision.sources import SourceError, open_source

    try:
        cal = _load_calibration(args.calibration)
    except ValueError as exc:
        print(f"hil vision run: {exc}", file=sys.stderr)
        return 2
    stop = stop_on_signals()
    with Node(args.name, Deployment.from_args(args), rig=args.rig) as node:
        clock = make_clock(node, fast=args.fast, participant=False)
        try:
            source = bus_source(node, args.fast) if args.source == "bus" else open_source(
                args.source, now=clock.now)
        except SourceError as exc:
            node.event("error", "vision_source", str(exc))
            print(f"hil vision run: {exc}", file=sys.stderr)
            return 2
        encoder = EncoderNode(node, cal, jpeg_hz=args.jpeg_hz)
        # In fast mode, frames from the bus pace the clock; a device or file source has its own time.
        pacer = FastModePacer(node) if args.fast and args.source == "bus" else None
        print(f"hil vision run: tracking {source.name}", flush=True)
        try:
            return encoder.run(source, stop, pacer)
        finally:
            source.close()
            clock.stop()
