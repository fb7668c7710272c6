"""Camera path benchmark: the CPU one frame costs on its way through the fast-mode testbed (the rig's synthetic
render, the JPEG the rig puts on camera/frame, the encoder's decode and tracking, and the annotated JPEG the
encoder publishes on vision/frame, amortised over the frames), against the same path at an earlier revision (the
peer: its code taken from git, with its settings), measured in the same run, alternately, in fresh processes.

    .venv/bin/python bench/camera.py [--frames 100] [--repeat 2] [--peer REV|none]

Process CPU time (every thread of OpenCV's pool counted; the machine is shared, so wall time would measure the
neighbours), OpenCV's threads as each side's nodes set them; the fastest of `--repeat` passes per stage.  The default
peer is the revision before the camera path was made cheap (JPEG quality 95, an annotated JPEG every other frame,
OpenCV's default threads: PEER_SETTINGS)."""
from __future__ import annotations

import argparse
import io
import json
import math
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FPS = 10.0
PEER = "327864a"  # the camera path as it was before the per-frame work
# The peer's settings as it ran: the rig's JPEG quality (OpenCV's default), the encoder's JPEG rate in fast mode,
# OpenCV's default threads (0: left alone).  This tree's: its own constants, and one thread as its nodes set.
PEER_SETTINGS = {"jpeg_quality": 95, "jpeg_hz": 5.0, "threads": 0}
STAGES = ("render", "jpeg encode", "jpeg decode", "track", "annotate")


def measure(frames: int, jpeg_quality: int, jpeg_hz: float) -> dict[str, float]:
    """CPU ms per frame of each stage, for the code first on sys.path."""
    import cv2
    import numpy as np

    from rig.camera import CameraConfig, SyntheticCamera
    from vision import Frame, Tracker
    from vision.draw import annotate

    cam, tracker = SyntheticCamera(CameraConfig()), Tracker()
    cost = dict.fromkeys(STAGES, 0.0)
    hues = {}
    last_jpeg = -math.inf
    for i in range(frames):
        t = i / FPS
        theta = math.radians(5.0) * t  # 5 deg/s
        start = time.process_time()
        image = cam.render(theta, math.radians(5.0), t)
        cost["render"] += time.process_time() - start
        start = time.process_time()
        _, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality])
        cost["jpeg encode"] += time.process_time() - start
        start = time.process_time()
        decoded = cv2.imdecode(np.frombuffer(buf.tobytes(), np.uint8), cv2.IMREAD_COLOR)
        cost["jpeg decode"] += time.process_time() - start
        start = time.process_time()
        meas = tracker.update(Frame(i, t, decoded))
        cost["track"] += time.process_time() - start
        if jpeg_hz > 0 and t - last_jpeg >= 1.0 / jpeg_hz:  # the encoder node's rule, in testbed time
            start = time.process_time()
            hues = {c.name: c.hue_deg for c in tracker.detector.colours}
            cv2.imencode(".jpg", annotate(decoded, meas, tracker.centre_px, meas.angle_deg, hues),
                         [cv2.IMWRITE_JPEG_QUALITY, 80])
            cost["annotate"] += time.process_time() - start
            last_jpeg = t
    return {k: 1e3 * v / frames for k, v in cost.items()}


def _child(tree: Path, frames: int, settings: dict[str, float]) -> dict[str, float]:
    out = subprocess.run([sys.executable, __file__, "--measure", str(tree), "--frames", str(frames),
                          "--jpeg-quality", str(settings["jpeg_quality"]), "--jpeg-hz", str(settings["jpeg_hz"]),
                          "--threads", str(settings["threads"])],
                         capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(tree)})
    if out.returncode != 0:
        raise RuntimeError(out.stderr.strip().splitlines()[-1] if out.stderr.strip() else "no output")
    return json.loads(out.stdout)


def _checkout(rev: str, into: Path) -> None:
    """The tree at `rev`, from this repository's git."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], capture_output=True)
    if archive.returncode != 0:
        raise RuntimeError(f"git archive {rev}: {archive.stderr.decode().strip()}")
    with tarfile.open(fileobj=io.BytesIO(archive.stdout)) as tar:
        tar.extractall(into, filter="data")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=100, help="frames to time (default 100)")
    ap.add_argument("--repeat", type=int, default=2, help="passes of each side, alternately (default 2)")
    ap.add_argument("--peer", default=PEER, help=f"git revision of the peer (default {PEER}), or none")
    ap.add_argument("--measure", metavar="TREE", help=argparse.SUPPRESS)  # a child: measure the code in TREE
    ap.add_argument("--jpeg-quality", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--jpeg-hz", type=float, help=argparse.SUPPRESS)
    ap.add_argument("--threads", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.measure:
        sys.path.insert(0, args.measure)
        if args.threads:
            import cv2

            cv2.setNumThreads(args.threads)
        print(json.dumps(measure(args.frames, args.jpeg_quality, args.jpeg_hz)))
        return 0

    sys.path.insert(0, str(ROOT))
    import cv2

    from rig.camera import JPEG_QUALITY
    from vision.node import JPEG_HZ_FAST

    sides = {"this tree": (ROOT, {"jpeg_quality": JPEG_QUALITY, "jpeg_hz": JPEG_HZ_FAST, "threads": 1})}
    with tempfile.TemporaryDirectory() as tmp:
        if args.peer != "none":
            try:
                _checkout(args.peer, Path(tmp))
                sides[f"peer {args.peer}"] = (Path(tmp), PEER_SETTINGS)
            except RuntimeError as exc:
                print(f"bench/camera.py: no peer ({exc})", file=sys.stderr)
        best: dict[str, dict[str, float]] = {}
        for _ in range(args.repeat):
            for name, (tree, settings) in sides.items():
                got = _child(tree, args.frames, settings)
                best[name] = {k: min(v, best.get(name, got)[k]) for k, v in got.items()}
    print(f"640x480 at {FPS:g} fps, {args.frames} frames, 5 deg/s, OpenCV {cv2.__version__}; CPU ms per frame, "
          f"fastest of {args.repeat} passes")
    for name, (_, settings) in sides.items():
        threads = settings["threads"] or cv2.getNumThreads()
        print(f"  {name}: camera JPEG quality {settings['jpeg_quality']}, annotated JPEGs at "
              f"{settings['jpeg_hz']:g} Hz of testbed time, OpenCV threads {threads}")
    names = list(sides)
    print(f"{'stage':12s}" + "".join(f"{n:>18s}" for n in names) + ("     ratio" if len(names) > 1 else ""))
    totals = {n: sum(best[n].values()) for n in names}
    for stage in (*STAGES, "total"):
        vals = [totals[n] if stage == "total" else best[n][stage] for n in names]
        ratio = f"{vals[1] / vals[0]:9.1f}x" if len(vals) > 1 and vals[0] > 0 else ""
        print(f"{stage:12s}" + "".join(f"{v:18.2f}" for v in vals) + ratio)
    for n in names:
        print(f"{n}: {totals[n] * FPS / 1e3:.3f} CPU s per testbed second at {FPS:g} fps "
              f"({100 * totals[n] / (1e3 / FPS):.1f} % of the {1e3 / FPS:.0f} ms frame period)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
