"""TruthSim: the whole rig stepped at a fixed rate, with no bus: dynamics, disturbances, lamp, thrusters, sensors,
faults. Each step returns what the rig node should publish. The run is a function of (config, seed, commands):
time is step_index * step_s, and each model draws from its own child of one SeedSequence, so a fault's noise never
shifts the gyro noise and the same seed gives the same run bit for bit.

Order within a step (TSATsim 4.1): sample the sensors on the state at t, then the actuators, then integrate to t+dt.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rig.config import RigConfig
from rig.disturbances import RigDisturbances
from rig.dynamics import Quat, RigidBody, Vec3, quat_about_z
from rig.faults import Fault, FaultBook
from rig.lamp import Lamp, LampState
from rig.sensors import SensorReading, SensorSuite
from rig.thrusters import ThrusterBank


@dataclass(frozen=True, slots=True)
class TruthSample:
    t: float
    q: Quat               # scalar last, lab -> SBF
    w: Vec3               # SBF body rates, rad/s
    angle_rad: float      # about SBF-Z, unwrapped in testbed mode
    torque_Nm: Vec3       # total torque applied over the step that starts at t


@dataclass(frozen=True, slots=True)
class ThrusterSample:
    t: float
    commands: tuple[float, ...]   # quantised fractions 0..1
    levels: tuple[float, ...]     # fractions the PPU has reached
    thrust_N: tuple[float, ...]   # after efficiency and faults
    torque_Nm: Vec3


@dataclass(slots=True)
class Tick:
    """What one step produces; ``None``/empty where nothing is due this step."""

    t: float
    truth: TruthSample | None = None
    readings: list[SensorReading] = field(default_factory=list)
    thrusters: ThrusterSample | None = None
    lamp: LampState | None = None
    fault_events: list[tuple[Fault, str]] = field(default_factory=list)


def _every(rate_hz: float, step_s: float) -> int:
    return max(1, round(1.0 / (rate_hz * step_s)))


class TruthSim:
    def __init__(self, cfg: RigConfig | None = None, seed: int | None = None):
        self.cfg = cfg = cfg or RigConfig()
        self.seed = cfg.sim.seed if seed is None else seed
        dist_rng, sun_rng, gyro_rng, mag_rng, fault_rng = (
            np.random.Generator(np.random.PCG64(s)) for s in np.random.SeedSequence(self.seed).spawn(5))
        self.dt = cfg.sim.step_s
        testbed = cfg.sim.mode == "testbed"
        ini = cfg.initial
        q0 = ini.quaternion if (ini.quaternion and not testbed) else quat_about_z(math.radians(ini.angle_deg))
        w0 = ini.omega_rad_s if (ini.omega_rad_s and not testbed) else (0.0, 0.0, math.radians(ini.rate_deg_s))
        self.body = RigidBody(cfg.body.inertia(), testbed, q0, w0)
        self.faults = FaultBook(fault_rng, cfg.faults)
        self.disturbances = RigDisturbances(cfg.disturbances, dist_rng, axes=1 if testbed else 3)
        self.lamp = Lamp(cfg.lamp)
        self.thrusters = ThrusterBank(cfg.thrusters, self.faults)
        self.sensors = SensorSuite(cfg, (sun_rng, gyro_rng, mag_rng), self.faults)
        self._k = 0
        self._truth_every = _every(cfg.sim.truth_rate_hz, self.dt)
        self._state_every = _every(cfg.sim.state_rate_hz, self.dt)

    @property
    def t(self) -> float:
        return self._k * self.dt

    def command_thrusters(self, fractions: list[float] | tuple[float, ...]) -> None:
        self.thrusters.command(fractions)

    def command_lamp(self, **changes: float | bool | None) -> LampState:
        return self.lamp.command(self.t, **changes)  # type: ignore[arg-type]

    def inject(self, fault: Fault) -> None:
        self.faults.add(fault)

    def clear_faults(self, target: str) -> None:
        self.faults.clear(target, self.t)

    def step(self) -> Tick:
        t, k = self.t, self._k
        body, thr, dist = self.body, self.thrusters, self.disturbances
        q, w = body.q, body.w
        lamp = self.lamp.state(t)
        tick = Tick(t, readings=self.sensors.sample(t, q, w, lamp), fault_events=self.faults.transitions(t))
        thr.advance(t, self.dt)
        dist.advance(self.dt)
        tt = thr.torque

        def torque(qs: Quat, ws: Vec3) -> Vec3:
            d = dist.torque(qs, ws)
            return (tt[0] + d[0], tt[1] + d[1], tt[2] + d[2])

        if k % self._truth_every == 0:
            d0 = dist.torque(q, w)
            tick.truth = TruthSample(t, q, w, body.angle, (tt[0] + d0[0], tt[1] + d0[1], tt[2] + d0[2]))
        if k % self._state_every == 0:
            tick.thrusters = ThrusterSample(t, tuple(thr.commands), tuple(thr.levels), tuple(thr.thrusts_N()), tt)
            tick.lamp = lamp
        body.step(self.dt, torque)
        self._k = k + 1
        return tick

    def run(self, duration_s: float) -> list[Tick]:
        """Step for ``duration_s`` of testbed time and return every tick (for tests and offline use)."""
        n = round(duration_s / self.dt)
        return [self.step() for _ in range(n)]
