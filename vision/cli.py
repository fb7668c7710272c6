"""`hil vision calibrate | track | run`. Only argparse at import time: OpenCV comes with the command that runs."""

from __future__ import annotations

import argparse
import sys
import logging
from pathlib import Path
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

    c = vsub.add_parser("calibrate", help="learn a plate (its dots' colours, places, sizes), the rotation centre and "
                                          "the SBF sign from a clip of it turning (or a still)")
    c.add_argument("source", help=SOURCE_HELP)
    c.add_argument("-o", "--out", default="vision_calibration.toml", help="calibration file to write")
    c.add_argument("--picture", help="picture of the fitted pattern to write (default: the calibration file's "
                                     "name with .png)")
    c.add_argument("--frames", type=int, default=900, help="use at most this many frames (default 900)")
    turn = c.add_mutually_exclusive_group()
    turn.add_argument("--turn", choices=("+z", "-z"),
                      help="how the EM turned about SBF-Z during the clip: sets the SBF sign from the turn seen")
    turn.add_argument("--rig-config", help="rig config TOML whose [initial] rate_deg_s gives the direction of turn")
    turn.add_argument("--sbf-sign", type=int, choices=(-1, 1), default=-1,
                      help="SBF-Z angle = sign * camera angle + zero, given directly (default -1: camera below)")
    c.add_argument("--sbf-zero-deg", type=float, default=0.0, help="SBF-Z angle at camera angle 0")
    c.add_argument("--fps", type=float, default=30.0, help="frame rate of an image folder")
    c.set_defaults(func=_calibrate)

    t = vsub.add_parser("track", help="track footage offline to a CSV (frame_index,t_seconds,angle_deg,quality,dots)")
    t.add_argument("source", help=SOURCE_HELP)
    t.add_argument("--csv", required=True, help="output CSV; angle_deg is empty where the encoder is lost")
    t.add_argument("--calibration", help="calibration file (default: learn the plate from the footage's first frames)")
    t.add_argument("--fps", type=float, default=30.0, help="frame rate of an image folder")
    t.set_defaults(func=_track)

    r = vsub.add_parser("run", help="the encoder node: angle messages at the camera rate, annotated JPEGs")
    node_options(r, "vision")
    r.add_argument("--source", default="bus", help=f"'bus' (camera/frame topic, default) or {SOURCE_HELP}")
    r.add_argument("--calibration", help="calibration file (default: learn the plate from the first frames)")
    r.add_argument("--jpeg-hz", type=float, help="annotated JPEGs a second of testbed time (default 5, with --fast 1; "
                   "0: none)")
    r.set_defaults(func=_run)


def _load_calibration(path: str | None) -> Calibration | None:
    from vision.calibration import Calibration

    return Calibration.load(path) if path else None


def _turn_from_rig_config(path: str) -> str:
    """The sign of the rig config's `[initial] rate_deg_s`, read from the file itself: vision sits below rig in the
    layers (pyproject's import contract), so it reads the one key rather than importing the rig's config."""
    from bridge.tables import ConfigError, read_toml

    try:
        rate = read_toml(path).get("initial", {}).get("rate_deg_s", 0.0)
    except ConfigError as exc:
        raise ValueError(str(exc)) from None
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or rate != rate:
        raise ValueError(f"{path}: [initial] rate_deg_s must be a number, got {rate!r}")
    if rate == 0:
        raise ValueError(f"{path}: [initial] rate_deg_s is 0, so it gives no direction of turn; use --turn")
    return "+z" if rate > 0 else "-z"


def _calibrate(args: argparse.Namespace) -> int:
    import cv2

    from vision.offline import calibrate
    from vision.sources import SourceError, open_source

    picture = args.picture or str(Path(args.out).with_suffix(".png"))
    try:
        turn = _turn_from_rig_config(args.rig_config) if args.rig_config else args.turn
        with open_source(args.source, fps=args.fps) as source:
            result = calibrate(source, args.frames, args.sbf_sign, args.sbf_zero_deg, turn)
    except (SourceError, ValueError) as exc:
        print(f"hil vision calibrate: {exc}", file=sys.stderr)
        return 2
    cal = result.calibration
    cal.save(args.out)
    if not cv2.imwrite(picture, result.picture):
        print(f"hil vision calibrate: cannot write the picture {picture}")
        return 2
    centre = f"({cal.centre_px[0]:.2f}, {cal.centre_px[1]:.2f}) px" if cal.centre_px else "not found (turned < 20 deg)"
    dots = ", ".join(f"{n} {cal.hues[n]:.0f} deg {cal.areas.get(n, 0):.0f} px" for n in cal.dots)
    print(f"{result.summary}\nwrote {args.out}: {len(cal.dots)} dots ({dots}); rotation centre {centre}; "
          f"SBF-Z = {cal.sbf_sign:+d} x camera angle + {cal.sbf_zero_deg:g} deg ({cal.notes['sbf_sign_from']})\n"
          f"wrote {picture}: the frame with the fitted pattern; check every dot is ringed and named")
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
    from bridge.clock import clock_factory
    from bridge.deployment import Deployment
    from bridge.lifecycle import stop_on_signals
    from bridge.node import Node

    stop = stop_on_signals()
    # On the bus first (with its clock, so the first heartbeat carries testbed time), then OpenCV and the
    # encoder's set-up: a (re)started encoder is seen within 2 s. A bad calibration still ends it in one line.
    with Node(args.name, Deployment.from_args(args), rig=args.rig,
              clock=clock_factory(args.fast, participant=False)) as node:
        clock = node.clock
        from vision.node import JPEG_HZ_FAST, JPEG_HZ_REALTIME, EncoderNode, bus_source
        from vision.sources import SourceError, open_source

        try:
            cal = _load_calibration(args.calibration)
        except ValueError as exc:
            clock.stop()
            print(f"hil vision run: {exc}", file=sys.stderr)
            return 2
        import cv2

        cv2.setNumThreads(1)  # small per-frame operations: OpenCV's pool costs more than it saves (bench/camera.py)
        jpeg_hz = args.jpeg_hz if args.jpeg_hz is not None else JPEG_HZ_FAST if args.fast else JPEG_HZ_REALTIME
        encoder = EncoderNode(node, cal, jpeg_hz=jpeg_hz)
        if args.fast and args.source == "bus":  # lockstep: each frame handled in its subscription (vision/node.py)
            encoder.track_bus_in_lockstep()
            node.start()
            print("hil vision run: tracking bus camera/frame in lockstep", flush=True)
            stop.wait()
            clock.stop()
            return 0
        try:
            source = bus_source(node) if args.source == "bus" else open_source(args.source, now=clock.now)
        except SourceError as exc:
            node.event("error", "vision_source", str(exc))
            print(f"hil vision run: {exc}", file=sys.stderr)
            return 2
        node.start()
        print(f"hil vision run: tracking {source.name}", flush=True)
        try:
            return encoder.run(source, stop)
        finally:
            source.close()
            clock.stop()
