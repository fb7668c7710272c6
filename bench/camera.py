"""Camera path benchmark: the CPU one frame costs on its way through the fast-mode testbed (the rig's synthetic
render, the JPEG the rig puts on camera/frame, the encoder's decode and tracking), against the frame period at
10 fps measured in the same run.

    .venv/bin/python bench/camera.py [--frames 100]
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rig.camera import CameraConfig, SyntheticCamera  # noqa: E402
from vision import Frame, Tracker  # noqa: E402

FPS = 10.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=100, help="frames to time (default 100)")
    args = ap.parse_args()
    cam, tracker = SyntheticCamera(CameraConfig()), Tracker()
    cost = {"render": 0.0, "jpeg encode": 0.0, "jpeg decode": 0.0, "track": 0.0}
    for i in range(args.frames):
        t = i / FPS
        theta = math.radians(5.0) * t  # 5 deg/s
        start = time.process_time()
        image = cam.render(theta, math.radians(5.0), t)
        cost["render"] += time.process_time() - start
        start = time.process_time()
        _, buf = cv2.imencode(".jpg", image)
        cost["jpeg encode"] += time.process_time() - start
        start = time.process_time()
        decoded = cv2.imdecode(np.frombuffer(buf.tobytes(), np.uint8), cv2.IMREAD_COLOR)
        cost["jpeg decode"] += time.process_time() - start
        start = time.process_time()
        tracker.update(Frame(i, t, decoded))
        cost["track"] += time.process_time() - start
    per_frame = {k: 1e3 * v / args.frames for k, v in cost.items()}
    total = sum(per_frame.values())
    print(f"{image.shape[1]}x{image.shape[0]}, {args.frames} frames, CPU ms per frame: "
          + ", ".join(f"{k} {v:.1f}" for k, v in per_frame.items()) + f"; total {total:.1f} ms")
    print(f"at {FPS:g} fps: {total * FPS / 1e3:.2f} CPU s per testbed second, {100 * total / (1e3 / FPS):.0f} % of "
          f"the {1e3 / FPS:.0f} ms frame period")


if __name__ == "__main__":
    main()
