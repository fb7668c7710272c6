"""Camera encoder benchmark: colour-dot tracker vs OpenCV ArUco marker pose, same frames, same run, one core.

For each scenario the synthetic camera renders the same trajectory twice at 640x480, once with the dot plate and
once with an ArUco marker plate (same camera, lighting, noise, blur, cables, glare); both go through a video
file with each codec (lossless HuffYUV, and MJPG as a USB camera sends it) and are read back.  Each method is
timed on one core in process CPU time (the machine is shared: wall time would measure the neighbours), decoding
excluded: for the dots the whole `Tracker.update` (frame checks included),
for ArUco `detectMarkers` with sub-pixel corners plus `solvePnP` IPPE_SQUARE with the true intrinsics and
distortion.  Both are scored against the ground truth.

    .venv/bin/python bench/vision.py [--seconds 2] [--repeat 3] [--codecs huffyuv,mjpg] [--scenarios static,...]
                                     [--matrix card4-spin45,...|none] [--matrix-seconds 1.5]

`blind` counts the frames on which fewer than two dots are visible (black frames): "lost" there is right.

The second part is the plate matrix of the independent test renderer (tests/plate_render.py): plates the encoder
has never seen (card, metal, LEDs; 3 to 6 hues; 8 to 40 px), learnt from the clip itself (`vision.offline.learn`,
not timed, like decoding), then tracked from the first frame; the peer sees the same scene with an ArUco marker on
the plate instead of the dots (and no cable over it).  The zero of a learnt plate is its own, so errors are taken
about their median; `false` counts angles more than 0.5 deg off."""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bridge.attitude import wrap  # noqa: E402
from rig.camera import CameraConfig  # noqa: E402
from rig.camera_clip import scenario_camera, write_video  # noqa: E402
from vision import Frame, Tracker  # noqa: E402
from vision.offline import learn  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from plate_render import MATRIX, render_clip, write_clip  # noqa: E402


def render(scenario: str, seconds: float, plate: str) -> tuple[list[np.ndarray], np.ndarray, np.ndarray, CameraConfig]:
    """Frames, truth camera angle, and which frames show fewer than two dots (nothing can be measured)."""
    cam, traj = scenario_camera(scenario, seconds, CameraConfig(plate=plate))
    n = int(round(seconds * cam.cfg.fps))
    frames, truth, blind = [], [], []
    for i in range(n):
        t = i / cam.cfg.fps
        theta, omega = traj(t)
        frames.append(cam.render(theta, omega, t))
        truth.append(cam.camera_angle_deg(theta))
        blind.append(len(cam.visible_dots(theta, t)) < 2)
    return frames, np.array(truth), np.array(blind), cam.cfg


def through_codec(frames: list[np.ndarray], fps: float, codec: str, folder: Path) -> list[np.ndarray]:
    """Write a video file with the codec and read it back (decoding is not timed)."""
    path = folder / f"clip_{codec}.avi"
    write_video(path, frames, fps, codec)
    return read_back(path)


def best_of(repeat: int, run, *args) -> tuple[list[float | None], float]:
    """Fastest of `repeat` full passes: the machine is shared, the minimum is the method's own cost."""
    runs = [run(*args) for _ in range(repeat)]
    return runs[0][0], min(dt for _, dt in runs)


def run_dots(frames: list[np.ndarray], fps: float, calibration=None) -> tuple[list[float | None], float]:
    tracker = Tracker(calibration)
    out, start = [], time.process_time()
    for i, image in enumerate(frames):
        m = tracker.update(Frame(i, i / fps, image))
        out.append(m.angle_deg)
    return out, time.process_time() - start


def run_aruco(frames: list[np.ndarray], cfg: CameraConfig) -> tuple[list[float | None], float]:
    k = np.array([[cfg.focal_px, 0, (cfg.width - 1) / 2], [0, cfg.focal_px, (cfg.height - 1) / 2], [0, 0, 1]])
    return aruco_angles(frames, cfg.aruco_dictionary, cfg.aruco_id, cfg.aruco_size_mm, k,
                        np.array([cfg.dist_k1, cfg.dist_k2, 0.0, 0.0, 0.0]))


def aruco_angles(frames: list[np.ndarray], dictionary: str, marker_id: int, size_mm: float, k: np.ndarray,
                 dist: np.ndarray) -> tuple[list[float | None], float]:
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary)), params)
    h = size_mm / 2
    obj = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], np.float32)
    out, unwrap, start = [], None, time.process_time()
    for image in frames:
        corners, ids, _ = detector.detectMarkers(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY))
        hit = [c for c, i in zip(corners, ids.ravel() if ids is not None else []) if i == marker_id]
        if not hit:
            out.append(None)
            continue
        ok, rvec, _ = cv2.solvePnP(obj, hit[0].reshape(4, 2), k, dist, flags=cv2.SOLVEPNP_IPPE_SQUARE)
        r, _ = cv2.Rodrigues(rvec)
        angle = math.degrees(math.atan2(-r[1, 0], r[0, 0]))  # marker x axis, counter-clockwise on the display
        unwrap = angle if unwrap is None else unwrap + wrap(angle - unwrap, 360.0)
        out.append(unwrap if ok else None)
    return out, time.process_time() - start


def score(angles: list[float | None], truth: np.ndarray) -> tuple[float, float, int]:
    got = np.array([np.nan if a is None else a for a in angles])
    ok = ~np.isnan(got)
    err = got[ok] - truth[ok]
    err -= 360 * np.round(err / 360)
    if not ok.any():
        return math.nan, math.nan, len(got)
    return float(np.sqrt(np.mean(err**2))), float(np.abs(err).max()), int((~ok).sum())


def read_back(path: Path) -> list[np.ndarray]:
    """Every frame of a video file, decoded."""
    cap, out = cv2.VideoCapture(str(path)), []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        out.append(frame)
    cap.release()
    return out


def matrix(names: list[str], seconds: float, codecs: list[str], repeat: int) -> dict[str, list[float]]:
    """The independent renderer's plates: learnt from the clip, then tracked; ArUco on the same scene."""
    print(f"\nplate matrix (tests/plate_render.py), {seconds:g} s at 30 fps per plate, learnt from the clip")
    print(f"{'plate/codec':<22}{'frames':<8}{'method':<8}{'fps':>8}{'RMS deg':>10}{'max deg':>10}{'lost':>6}"
          f"{'false':>7}")
    totals = {"dots": [0, 0.0], "aruco": [0, 0.0]}
    for name in names:
        scene = MATRIX[name].with_(seconds=seconds)
        dots, peer = render_clip(scene), render_clip(scene.with_(aruco=True, cable_on_plate=False))
        s = scene
        k = np.array([[s.focal_px, 0, s.principal[0]], [0, s.focal_px, s.principal[1]], [0, 0, 1.0]])
        for codec in codecs:
            with tempfile.TemporaryDirectory() as tmp:
                dot_frames = read_back(write_clip(dots, Path(tmp) / "dots.avi", codec))
                peer_frames = read_back(write_clip(peer, Path(tmp) / "aruco.avi", codec))
            cal, _, _ = learn(Frame(i, i / s.fps, f) for i, f in enumerate(dot_frames))
            runs = (("dots", best_of(repeat, run_dots, dot_frames, s.fps, cal)),
                    ("aruco", best_of(repeat, aruco_angles, peer_frames, "DICT_4X4_50", 7, 60.0, k,
                                      np.array(s.distortion + (0.0,)))))
            for method, (angles, dt) in runs:
                got = np.array([np.nan if a is None else a for a in angles])
                ok = ~np.isnan(got)
                err = got[ok] - dots.camera_angle_deg[ok]
                err -= 360 * np.round(err / 360)
                err -= np.median(err) if ok.any() else 0.0
                totals[method][0] += len(angles)
                totals[method][1] += dt
                print(f"{name + '/' + codec:<22}{len(angles):<8}{method:<8}{len(angles) / dt:8.0f}"
                      f"{np.sqrt(np.mean(err ** 2)) if ok.any() else math.nan:10.4f}"
                      f"{np.abs(err).max() if ok.any() else math.nan:10.4f}{int((~ok).sum()):6d}"
                      f"{int((np.abs(err) > 0.5).sum()):7d}")
    return totals


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--scenarios", default="static,spin10,spin45,slew,lighting-ramp,occlusion,glare,blackout")
    ap.add_argument("--repeat", type=int, default=3, help="timing passes per method (the fastest counts)")
    ap.add_argument("--codecs", default="huffyuv,mjpg", help="through which video codecs (lossless, USB-camera)")
    ap.add_argument("--matrix", default=",".join(MATRIX), help="plates of the independent renderer, or 'none'")
    ap.add_argument("--matrix-seconds", type=float, default=1.5)
    args = ap.parse_args()
    cv2.setNumThreads(1)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    print(f"640x480, {args.seconds:g} s at 30 fps per scenario, one core (cv2 threads 1, pinned), CPU time")
    print(f"{'scenario/codec':<22}{'frames':<8}{'method':<8}{'fps':>8}{'RMS deg':>10}{'max deg':>10}{'lost':>6}"
          f"{'blind':>7}")
    totals = {"dots": [0, 0.0], "aruco": [0, 0.0]}
    for scenario in [] if args.scenarios == "none" else args.scenarios.split(","):
        dot_frames, truth, blind, cfg = render(scenario, args.seconds, "dots")
        aruco_frames, _, _, acfg = render(scenario, args.seconds, "aruco")
        for label in args.codecs.split(","):
            with tempfile.TemporaryDirectory() as tmp:
                dots = through_codec(dot_frames, cfg.fps, label, Path(tmp))
                aruco = through_codec(aruco_frames, cfg.fps, label, Path(tmp))
            for method, (angles, dt) in (("dots", best_of(args.repeat, run_dots, dots, cfg.fps)),
                                         ("aruco", best_of(args.repeat, run_aruco, aruco, acfg))):
                rms, worst, lost = score(angles, truth)
                totals[method][0] += len(angles)
                totals[method][1] += dt
                print(f"{scenario + '/' + label:<22}{len(angles):<8}{method:<8}{len(angles) / dt:8.0f}"
                      f"{rms:10.4f}{worst:10.4f}{lost:6d}{int((blind).sum()):7d}")
    if args.scenarios != "none":
        fps = {k: n / t for k, (n, t) in totals.items()}
        print(f"overall: dots {fps['dots']:.0f} fps, ArUco {fps['aruco']:.0f} fps, "
              f"ratio {fps['dots'] / fps['aruco']:.2f}x")
    if args.matrix != "none":
        totals = matrix(args.matrix.split(","), args.matrix_seconds, args.codecs.split(","), args.repeat)
        fps = {k: n / t for k, (n, t) in totals.items()}
        print(f"matrix overall: dots {fps['dots']:.0f} fps, ArUco {fps['aruco']:.0f} fps, "
              f"ratio {fps['dots'] / fps['aruco']:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
