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

from rig.chamber import Chamber, GaugeSample
from rig.config import RigConfig
from rig.disturbances import RigDisturbances
from bridge.attitude import quat_z
from rig.dynamics import Quat, RigidBody, Vec3
from rig.faults import Fault, FaultBook
from rig.lamp import Lamp, LampState
from rig.sensors import SensorReading, SensorSuite
from rig.thrusters import PpuSample, ThrusterBank


@dataclass(frozen=True, slots=True)
class TruthSample:
    t: float
    q: Quat               # scalar last, lab -> SBF
    w: Vec3               # SBF body rates, rad/s
    angle_rad: float      # about SBF-Z, unwrapped in testbed mode


@dataclass(frozen=True, slots=True)
class ThrusterSample:
    t: float
    commands: tuple[float, ...]   # quantised fractions 0..1
    actual: tuple[float, ...]     # fractions reached after the PPU rise and any fault
    thrust_N: tuple[float, ...]   # after efficiency and faults
    torque_Nm: Vec3               # thruster torque over the last step


@dataclass(slots=True)
class Tick:
    """What one step produces; ``None``/empty where nothing is due this step."""

    t: float
    truth: TruthSample | None = None
    readings: list[SensorReading] = field(default_factory=list)
    thrusters: ThrusterSample | None = None
    ppu: PpuSample | None = None
    lamp: LampState | None = None
    fault_events: list[tuple[Fault, str]] = field(default_factory=list)
    gauge: GaugeSample | None = None


def _every(rate_hz: float, step_s: float) -> int:
    return max(1, round(1.0 / (rate_hz * step_s)))


class TruthSim:
    def __init__(self, cfg: RigConfig | None = None, seed: int | None = None):
        self.cfg = cfg = cfg or RigConfig()
        self.seed = cfg.sim.seed if seed is None else seed
        # spawn(n) children are keyed by index: the chamber's, added last, leaves the others' draws unchanged
        dist_rng, sun_rng, gyro_rng, mag_rng, fault_rng, chamber_rng = (
            np.random.Generator(np.random.PCG64(s)) for s in np.random.SeedSequence(self.seed).spawn(6))
        self.dt = cfg.sim.step_s
        testbed = cfg.sim.mode == "testbed"
        ini = cfg.initial
        q0 = ini.quaternion if (ini.quaternion and not testbed) else quat_z(math.radians(ini.angle_deg))
        w0 = ini.omega_rad_s if (ini.omega_rad_s and not testbed) else (0.0, 0.0, math.radians(ini.rate_deg_s))
        self.body = RigidBody(cfg.body.inertia(), testbed, q0, w0)
        self.faults = FaultBook(fault_rng, cfg.faults)
        self.disturbances = RigDisturbances(cfg.disturbances, dist_rng, axes=1 if testbed else 3)
        self.lamp = Lamp(cfg.lamp)
        self.thrusters = ThrusterBank(cfg.em.thrusters, self.faults)
        self.sensors = SensorSuite(cfg, (sun_rng, gyro_rng, mag_rng), self.faults)
        self.chamber = Chamber(cfg.chamber, self.faults, chamber_rng)
        self._gauge_every = _every(cfg.chamber.rate_hz, self.dt)
        self._k = 0
        self._truth_every = _every(cfg.sim.truth_rate_hz, self.dt)
        self._state_every = _every(cfg.sim.state_rate_hz, self.dt)

    @property
    def t(self) -> float:
        return self._k * self.dt

    def command_thrusters(self, fractions: list[float] | tuple[float, ...]) -> None:
        self.thrusters.command(fractions)

    def command_hv(self, on: bool) -> None:
        self.thrusters.set_hv(on)

    def command_lamp(self, **changes: float | bool | None) -> LampState:
        return self.lamp.command(self.t, **changes)  # type: ignore[arg-type]

    def inject(self, fault: Fault) -> None:
        self.faults.add(fault)

    def clear_faults(self, target: str) -> None:
        self.faults.clear(target, self.t)

    def observe(self) -> Tick:
        """What the rig shows at the current time t: truth, sensor readings due, states, fault transitions."""
        t, k = self.t, self._k
        body, thr = self.body, self.thrusters
        q, w = body.q, body.w
        lamp = self.lamp.state(t)
        tick = Tick(t, readings=self.sensors.sample(t, q, w, lamp), fault_events=self.faults.transitions(t))
        if k % self._truth_every == 0:
            tick.truth = TruthSample(t, q, w, body.angle)
        if k % self._state_every == 0:
            tick.thrusters = ThrusterSample(t, tuple(thr.commands), tuple(thr.actual()), tuple(thr.thrusts_N()),
                                            thr.torque)
            tick.ppu = thr.ppu(t)
            tick.lamp = lamp
        if k % self._gauge_every == 0:
            tick.gauge = self.chamber.read(t)
        return tick

    def advance(self) -> None:
        """Integrate from t to t + step under the commands in force now."""
        t = self.t
        thr, dist = self.thrusters, self.disturbances
        thr.advance(t, self.dt)
        dist.advance(self.dt)
        self.chamber.advance(t, self.dt)
        tt = thr.torque

        def torque(qs: Quat, ws: Vec3) -> Vec3:
            d = dist.torque(qs, ws)
            return (tt[0] + d[0], tt[1] + d[1], tt[2] + d[2])

        self.body.step(self.dt, torque)
        self._k += 1

    def step(self) -> Tick:
        tick = self.observe()
        self.advance()
        return tick

    def run(self, duration_s: float) -> list[Tick]:
        """Step for ``duration_s`` of testbed time and return every tick (for tests and offline use)."""
        n = round(duration_s / self.dt)
        return [self.step() for _ in range(n)]
