"""Test clips from the synthetic camera: named scenarios, a video writer and its ground truth.

A scenario is a truth trajectory theta(t) plus what the rig does to the picture (lighting ramp,
a cable over the dots, glare, black frames).  Cable and glare positions are computed from the
camera geometry, so a scenario means the same thing at any resolution.
"""

from __future__ import annotations

import csv
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from rig.camera import CameraConfig, Glare, LightRamp, Occluder, SyntheticCamera

Trajectory = Callable[[float], tuple[float, float]]  # t -> (theta rad, omega rad/s)

# Two lossless codecs (HuffYUV encodes 8x faster than FFV1) and what USB cameras send.
CODECS = {"ffv1": "FFV1", "huffyuv": "HFYU", "mjpg": "MJPG"}
TRUTH_COLUMNS = (
    "frame_index", "t_seconds", "theta_deg", "omega_deg_s", "camera_angle_deg", "visible_dots", "blackout",
)


def _spin(rate_deg_s: float, theta0_deg: float = 5.0) -> Trajectory:
    w = math.radians(rate_deg_s)
    return lambda t: (math.radians(theta0_deg) + w * t, w)


def _slew(duration: float, amplitude_deg: float = 60.0, hold: float = 0.3) -> Trajectory:
    """Rest, a cosine-profile slew (peak rate ~40 deg/s over a 3 s clip), rest."""
    a, span = math.radians(amplitude_deg), max(duration - 2 * hold, 1e-3)

    def f(t: float) -> tuple[float, float]:
        s = min(1.0, max(0.0, (t - hold) / span))
        rate = a * 0.5 * math.pi / span * math.sin(math.pi * s) if 0.0 < s < 1.0 else 0.0
        return a * 0.5 * (1 - math.cos(math.pi * s)), rate

    return f


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    trajectory: Callable[[float], Trajectory]  # duration -> trajectory
    effects: Callable[[SyntheticCamera, Trajectory, float], dict] = lambda cam, traj, dur: {}


def _track_cable(cam: SyntheticCamera, traj: Trajectory, dot: str, t0: float, t1: float) -> Occluder:
    """A cable that swings in at t0 over the stretch of the dot's path until t1, then away.

    At 10 deg/s a dot takes longer than a short clip to pass wholly under a fixed cable, so the
    cable moves instead; what the encoder sees (a dot gone, then back) is the same."""
    u0, v0 = cam.dot_pixel(dot, traj(t0)[0])
    u1, v1 = cam.dot_pixel(dot, traj(t1)[0])
    return Occluder(u0, v0, u1, v1, width_px=3.0 * cam.cfg.dot_radius_mm * cam.cfg.px_per_mm, t0=t0, t1=t1)


def _occlusion(cam: SyntheticCamera, traj: Trajectory, dur: float) -> dict:
    # Red hidden from 1/6 to 3/4 of the clip, green from 7/16 to 7/8: one, then two, then one, then none.
    return {"occluders": (
        _track_cable(cam, traj, "red", dur * 0.17, dur * 0.77),
        _track_cable(cam, traj, "green", dur * 0.43, dur * 0.87),
    )}


def _glare(cam: SyntheticCamera, traj: Trajectory, dur: float) -> dict:
    # One highlight on the blue dot's path at mid-clip (the dot crosses it), one on bare plate.
    scale = cam.cfg.px_per_mm
    u, v = cam.dot_pixel("blue", traj(dur * 0.5)[0])
    cu, cv = cam.axis_pixel()
    return {"glare": (
        Glare(u, v, radius_px=7.0 * scale, intensity=230.0),
        Glare(cu + 10 * scale, cv + 5 * scale, radius_px=9.0 * scale, intensity=255.0),
    )}


def _lighting(cam: SyntheticCamera, traj: Trajectory, dur: float) -> dict:
    # The lamp dims to 35 % and warms (less blue, more red) over the clip.
    return {"light_ramp": LightRamp(0.1 * dur, 0.9 * dur, 0.35, (0.7, 1.0, 1.3))}


def _blackout(cam: SyntheticCamera, traj: Trajectory, dur: float) -> dict:
    fps = cam.cfg.fps
    return {"blackouts": ((0.3 * dur, 0.3 * dur + 8 / fps), (0.7 * dur, 0.7 * dur + 2 / fps))}


SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("static", "plate at rest at 5 deg", lambda d: _spin(0.0)),
        Scenario("spin10", "constant 10 deg/s", lambda d: _spin(10.0)),
        Scenario("spin45", "constant 45 deg/s (the rate that blinds the EM's sun sensors)", lambda d: _spin(45.0)),
        Scenario("spin120", "constant 120 deg/s, several turns in a long clip", lambda d: _spin(120.0)),
        Scenario("slew", "rest, 60 deg cosine slew, rest", _slew),
        Scenario("lighting-ramp", "10 deg/s while the lamp dims to 35 % and warms", lambda d: _spin(10.0), _lighting),
        Scenario("occlusion", "10 deg/s, a cable hides one dot, then two", lambda d: _spin(10.0), _occlusion),
        Scenario("glare", "10 deg/s, a dot crosses a specular glare spot", lambda d: _spin(10.0), _glare),
        Scenario("blackout", "10 deg/s with 8 and then 2 black frames", lambda d: _spin(10.0), _blackout),
    )
}


def scenario_camera(
    name: str, duration: float, base: CameraConfig | None = None, width: int | None = None, height: int | None = None
) -> tuple[SyntheticCamera, Trajectory]:
    """The camera (with the scenario's effects) and trajectory for a named scenario."""
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; choose from {', '.join(SCENARIOS)}")
    cfg = base or CameraConfig()
    if width is not None or height is not None:
        w, h = width or cfg.width, height or cfg.height
        cfg = cfg.replace(width=w, height=h, focal_px=cfg.focal_px * w / cfg.width)
    scenario = SCENARIOS[name]
    traj = scenario.trajectory(duration)
    effects = scenario.effects(SyntheticCamera(cfg), traj, duration)
    return SyntheticCamera(cfg.replace(**effects) if effects else cfg), traj


def render_scenario(
    scenario: str, duration: float = 3.0, base: CameraConfig | None = None,
    width: int | None = None, height: int | None = None,
) -> tuple[list[np.ndarray], list[tuple], float]:
    """All frames of a scenario, their ground-truth rows (TRUTH_COLUMNS) and the frame rate."""
    cam, traj = scenario_camera(scenario, duration, base, width, height)
    frames, rows = [], []
    for i in range(int(round(duration * cam.cfg.fps))):
        t = i / cam.cfg.fps
        theta, omega = traj(t)
        frames.append(cam.render(theta, omega, t))
        rows.append((
            i, f"{t:.6f}", f"{math.degrees(theta):.6f}", f"{math.degrees(omega):.6f}",
            f"{cam.camera_angle_deg(theta):.6f}", len(cam.visible_dots(theta, t)), int(cam.is_blackout(t)),
        ))
    return frames, rows, cam.cfg.fps


def write_video(out: str | Path, frames: list[np.ndarray], fps: float, codec: str = "ffv1") -> None:
    if codec not in CODECS:
        raise ValueError(f"unknown codec {codec!r}; choose from {', '.join(CODECS)}")
    h, w = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(out), cv2.VideoWriter_fourcc(*CODECS[codec]), fps, (w, h))
    if not writer.isOpened():
        raise RuntimeError(f"OpenCV cannot write {codec} video to {out} (this build lacks the encoder or the path)")
    try:
        for frame in frames:
            writer.write(frame)
    finally:
        writer.release()


def write_truth(path: str | Path, rows: list[tuple]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(TRUTH_COLUMNS)
        w.writerows(rows)


def write_clip(
    out: str | Path,
    scenario: str,
    duration: float = 3.0,
    codec: str = "ffv1",
    base: CameraConfig | None = None,
    width: int | None = None,
    height: int | None = None,
) -> Path:
    """Render a scenario to a video file and a ground-truth CSV beside it; returns the CSV path."""
    out = Path(out)
    if codec not in CODECS:
        raise ValueError(f"unknown codec {codec!r}; choose from {', '.join(CODECS)}")
    frames, rows, fps = render_scenario(scenario, duration, base, width, height)
    write_video(out, frames, fps, codec)
    truth_path = out.with_suffix(".csv")
    write_truth(truth_path, rows)
    return truth_path


def read_truth(path: str | Path) -> dict[str, np.ndarray]:
    """The ground-truth CSV as columns of floats."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {c: np.array([float(r[c]) for r in rows]) for c in TRUTH_COLUMNS}


def render_clip_command(args) -> int:
    """`hil rig render-clip` (its options: rig/cli.py)."""
    for option, value, known in (("--scenario", args.scenario, SCENARIOS), ("--codec", args.codec, CODECS)):
        if value not in known:
            print(f"hil rig render-clip: {option} {value!r}: choose one of {', '.join(sorted(known))}",
                  file=sys.stderr)
            return 2
    try:
        base = CameraConfig.from_toml(args.camera_config, "camera") if args.camera_config else CameraConfig()
        if args.fps is not None:
            base = base.replace(fps=args.fps)
        width = height = None
        if args.size:
            try:
                width, height = (int(x) for x in args.size.lower().split("x"))
            except ValueError:
                raise ValueError(f"--size must look like 640x480, got {args.size!r}") from None
        truth = write_clip(args.out, args.scenario, args.duration, args.codec, base, width, height)
    except (OSError, ValueError, RuntimeError) as exc:
        print(f"hil rig render-clip: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.out} and {truth}")
    return 0
