"""Sessions with known torques for `hil identify`: the rig's truth simulator (rig.truth.TruthSim, not the
identification's model) flown open loop through a thruster pulse schedule, its angle seen by a camera with white
noise, lost frames and a few gross outliers, written as a real MCAP session with the recorder's topics."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from bridge import messages as m
from rig.config import RigConfig
from rig.truth import TruthSim
from sessions.writer import SessionWriter


def pulse_schedule(duration_s: float, level: float = 0.8, on_s: float = 8.0, period_s: float = 60.0,
                   thrusters: int = 2) -> list[tuple[float, list[float]]]:
    """Each period: thruster 0 on for `on_s` (spin up), coast, thruster 1 on for `on_s` (brake), coast; the next
    period starts from where the last left the angle, so the EM walks round in steps."""
    out: list[tuple[float, list[float]]] = []
    t = 0.0
    while t < duration_s:
        for k, start in enumerate((0.0, period_s / 2)):
            on = [0.0] * thrusters
            on[k % thrusters] = level
            out += [(t + start + 2.0, on), (t + start + 2.0 + on_s, [0.0] * thrusters)]
        t += period_s
    return [(ti, lv) for ti, lv in out if ti < duration_s]


def write_identify_session(path: Path, duration_s: float = 600.0, seed: int = 1, cfg: RigConfig | None = None,
                           schedule: list[tuple[float, list[float]]] | None = None, camera_noise_deg: float = 0.05,
                           camera_hz: float = 10.0, lost_fraction: float = 0.02, outliers: int = 0,
                           rig: str = "rig1") -> RigConfig:
    """Fly the session and write it; returns the rig config it was flown with."""
    cfg = cfg or RigConfig()
    cfg = replace(cfg, sim=replace(cfg.sim, seed=seed))
    sim = TruthSim(cfg)
    rng = np.random.default_rng(seed + 1000)
    schedule = sorted(schedule if schedule is not None else pulse_schedule(duration_s), key=lambda s: s[0])
    cam_every = round(1.0 / (camera_hz * cfg.sim.step_s))
    bad_frames = set(rng.choice(int(duration_s * camera_hz), size=outliers, replace=False).tolist()) if outliers else set()
    w = SessionWriter(path, fsync=False)
    w.metadata("session", {"rig": rig, "synthetic": "identify"})
    k = f"tsat/{rig}/"

    def put(key: str, msg: m.Msg) -> None:
        w.write(k + key, m.encode(msg), int(msg.t * 1e9))

    nxt, frame = 0, 0
    for step in range(int(round(duration_s / cfg.sim.step_s))):
        t = sim.t
        while nxt < len(schedule) and schedule[nxt][0] <= t + 1e-9:
            sim.command_thrusters(schedule[nxt][1])
            put("actuator/thrusters/cmd", m.ThrusterCommand(t=t, levels=list(schedule[nxt][1])))
            nxt += 1
        tick = sim.step()
        if step % cam_every == 0 and tick.truth is not None:
            angle = math.degrees(tick.truth.angle_rad)
            if step % (cam_every * 10) == 0:
                put("sim/truth/attitude", m.TruthAttitude(t=t, q=tick.truth.q, w=tick.truth.w, angle_deg=angle,
                                                          rate_deg_s=math.degrees(tick.truth.w[2])))
            lost = rng.random() < lost_fraction
            seen = angle + camera_noise_deg * rng.standard_normal() + (5.0 if frame in bad_frames else 0.0)
            put("vision/angle", m.VisionAngle(t=t, source="vision", frame_index=frame,
                                              angle_deg=None if lost else seen, rate_deg_s=None, quality=1.0,
                                              dots=0 if lost else 4, lost=lost, reason="blackout" if lost else ""))
            frame += 1
    w.close({})
    return cfg
