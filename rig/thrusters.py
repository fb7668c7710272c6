"""Electrospray thrusters as the rig sees them: commands 0..1 of full thrust, quantised to the PPU's 16 bits
(2.2.3), a first-order rise of the thrust level with time constant ``tau_s`` (the PPU voltage transient dominates,
2.2.4), per-thruster efficiency and misalignment, and faults scaling the output.

Choice: the lag acts on the thrust fraction, not on the voltage behind the I-V curve (2.2.4): the curve is not
known yet, and the PPU interface already maps fractions to voltages. Torque is r x F about the centre of mass.

The PPU (2.2.3) as its telemetry sees it (`ppu(t)`): per channel the voltage the interface applies for the level
reached (bridge.em_model.ThrusterConfig.voltage_for), signed by the polarity, which reverses `polarity_hz` times
a second, each reversal swinging the emitter through 0 V (|V| back as 1 - exp(-s / reversal_tau_s)); the current
the I-V curve draws at that voltage, plus any arc fault's; the thrust eq. 2.2 estimates from that V and I; and the
HV flag. HV off: no voltage, no emission, no thrust (the level drops to 0 and rises again from 0 once HV is back).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from bridge.em_model import ThrusterConfig, ThrustersConfig
from rig.dynamics import Vec3
from rig.faults import FaultBook


def _rotate(v: tuple[float, ...], rotvec_deg: tuple[float, ...]) -> Vec3:
    """Rodrigues rotation of ``v`` by the rotation vector ``rotvec_deg`` (deg)."""
    k = [math.radians(a) for a in rotvec_deg]
    th = math.sqrt(sum(a * a for a in k))
    if th == 0.0:
        return (v[0], v[1], v[2])
    k = [a / th for a in k]
    c, s = math.cos(th), math.sin(th)
    kv = k[0] * v[0] + k[1] * v[1] + k[2] * v[2]
    kxv = (k[1] * v[2] - k[2] * v[1], k[2] * v[0] - k[0] * v[2], k[0] * v[1] - k[1] * v[0])
    return tuple(v[i] * c + kxv[i] * s + k[i] * kv * (1.0 - c) for i in range(3))  # type: ignore[return-value]


@dataclass(frozen=True)
class ThrusterGeometry:
    """Where a thruster pushes, and the torque it gives at full thrust (N m) about the centre of mass."""

    position_m: Vec3
    direction: Vec3
    full_torque_Nm: Vec3
    full_thrust_N: float

    @classmethod
    def of(cls, cfg: ThrusterConfig) -> ThrusterGeometry:
        n = math.sqrt(sum(a * a for a in cfg.direction))
        if n == 0.0:
            raise ValueError("thruster direction must be non-zero")
        d = _rotate(tuple(a / n for a in cfg.direction), cfg.misalignment_deg)
        f = cfg.max_thrust_N * cfg.efficiency
        r = cfg.position_m
        torque = (r[1] * d[2] - r[2] * d[1], r[2] * d[0] - r[0] * d[2], r[0] * d[1] - r[1] * d[0])
        return cls((r[0], r[1], r[2]), d, (f * torque[0], f * torque[1], f * torque[2]), f)


class PpuSample(NamedTuple):
    """What the PPU feeds back at one instant, one entry a channel (bridge.messages.PpuTelemetry's fields)."""

    voltage_v: list[float]
    current_a: list[float]
    polarity: list[int]
    hv_enabled: list[bool]
    thrust_est_n: list[float]


class ThrusterBank:
    def __init__(self, cfg: ThrustersConfig, faults: FaultBook):
        self.cfg = cfg
        self.hv_on = cfg.hv_on_at_start
        self.geometry = tuple(ThrusterGeometry.of(u) for u in cfg.units)
        self._tau = tuple(u.tau_s for u in cfg.units)
        self._full = 2 ** cfg.command_bits - 1
        self._faults = faults
        self.commands = [0.0] * len(self.geometry)
        self.levels = [0.0] * len(self.geometry)     # thrust fraction the PPU has reached
        self._scale = [1.0] * len(self.geometry)
        self._torque: Vec3 = (0.0, 0.0, 0.0)
        self._applied = [(0.0, 0.0)] * len(self.geometry)  # (level, voltage): a steady level is not solved again

    def __len__(self) -> int:
        return len(self.geometry)

    def command(self, fractions: list[float] | tuple[float, ...]) -> None:
        """Set the commands; clipped to 0..1 and quantised to the PPU's resolution. Extra entries are an error."""
        if len(fractions) > len(self.geometry):
            raise ValueError(f"{len(fractions)} thruster commands for {len(self.geometry)} thrusters")
        for i, c in enumerate(fractions):
            c = 0.0 if not math.isfinite(c) else min(1.0, max(0.0, float(c)))
            self.commands[i] = round(c * self._full) / self._full

    def set_hv(self, on: bool) -> None:
        """Switch the PPU's high voltage (every channel). Off, the emitters stop at once: the levels drop to 0."""
        self.hv_on = bool(on)
        if not self.hv_on:
            self.levels = [0.0] * len(self.geometry)

    def advance(self, t: float, dt: float) -> None:
        """Move each level toward its command by the exact first-order response over ``dt``; the torque held
        over the step is the exact mean of that response, so the impulse is right at any step size."""
        tx = ty = tz = 0.0
        for i, g in enumerate(self.geometry):
            cmd, start, tau = self.commands[i] if self.hv_on else 0.0, self.levels[i], self._tau[i]
            decay = math.exp(-dt / tau)
            mean = cmd + (start - cmd) * tau / dt * (1.0 - decay)
            self.levels[i] = cmd + (start - cmd) * decay
            self._scale[i] = s = self._faults.thrust_scale(i, t)
            a = mean * s
            tx += a * g.full_torque_Nm[0]
            ty += a * g.full_torque_Nm[1]
            tz += a * g.full_torque_Nm[2]
        self._torque = (tx, ty, tz)

    @property
    def torque(self) -> Vec3:
        """Body torque (N m) over the current step."""
        return self._torque

    def actual(self) -> list[float]:
        """Thrust fractions of max_thrust_N after the rise, efficiency aside, and any fault."""
        return [lv * s for lv, s in zip(self.levels, self._scale)]

    def thrusts_N(self) -> list[float]:
        return [a * g.full_thrust_N for a, g in zip(self.actual(), self.geometry)]

    def polarity(self, t: float) -> tuple[int, float]:
        """(+1 or -1, seconds since the last reversal; inf before the first) at ``t``."""
        c = self.cfg
        since = t - c.polarity_phase_s
        if since < 0.0:
            return 1, math.inf
        k = math.floor(since * c.polarity_hz)
        return (1 if (k + 1) % 2 == 0 else -1), since - k / c.polarity_hz

    def ppu(self, t: float) -> PpuSample:
        """The PPU's feedback at ``t`` (see the module doc): applied V, drawn I, polarity, HV, eq. 2.2 thrust."""
        sign, since = self.polarity(t)
        swing = 1.0 - math.exp(-since / self.cfg.reversal_tau_s)
        out = PpuSample([], [], [], [], [])
        for i, unit in enumerate(self.cfg.units):
            level = self.levels[i]
            if self._applied[i][0] != level:
                self._applied[i] = (level, unit.voltage_for(level, self.cfg.max_voltage_v))
            v = self._applied[i][1] * swing if self.hv_on else 0.0
            amps = unit.current_a(v) + self._faults.arc_current(i, t) if self.hv_on else 0.0
            out.voltage_v.append(sign * v if v else 0.0)
            out.current_a.append(amps)
            out.polarity.append(sign if self.hv_on else 0)
            out.hv_enabled.append(self.hv_on)
            out.thrust_est_n.append(unit.thrust_n(v, amps))
        return out
