"""The vacuum chamber (thesis 5.1.4, the Astrovac the control tests run in): pump-down, leaks, a vent, and the gauge
that reads it, so the thrust interlock has a pressure to judge with no chamber at hand.

The model is the textbook gas balance of a pumped volume (one lumped volume, molecular and viscous flow alike):

    V dP/dt = -S(P) (P - P_base) + Q_outgas + Q_leak + C_vent (P_atm - P)

V the chamber volume, S the pump's speed (the roughing pump's above `crossover_pa`, the turbo's below), P_base the
pumps' own ultimate pressure, Q the gas loads (outgassing of the walls and the EM, a leak), C_vent the conductance of
an open vent valve. Over one step S is held, so the equation is linear and integrated exactly
(P -> P_eq + (P - P_eq) exp(-k dt), k = (S + C_vent) / V): a vent that reaches the limit in microseconds is right at
any step size. The pumped-down start is the equilibrium P_base + Q_outgas / S_turbo.

The gauge reads the pressure with a relative noise, within its measuring range (below: `underrange`, above:
`overrange`, Pfeiffer's statuses), at `rate_hz`. Faults, through the rig's FaultInjection path (rig/faults.py):
target `chamber`: `leak` (value: the leak's gas load, Pa m^3/s), `vent` (value: the vent valve's conductance, m^3/s;
0 takes the config's); target `gauge`: `stuck` (holds its reading), `noise` (adds relative noise of RMS `value`),
`bias` (adds `value` Pa), `dead` (no reading: status sensor_error).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rig.config import ChamberConfig
from rig.faults import CHAMBER_TARGET, GAUGE_TARGET, FaultBook


@dataclass(frozen=True, slots=True)
class GaugeSample:
    t: float
    status: str                 # bridge.messages.GaugeStatus
    pressure_pa: float | None   # None when the gauge gives no reading
    true_pa: float


class Chamber:
    def __init__(self, cfg: ChamberConfig, faults: FaultBook, rng: np.random.Generator):
        self.cfg, self._faults, self._rng = cfg, faults, rng
        self.pressure_pa = self.ultimate_pa() if cfg.start == "pumped" else cfg.atmosphere_pa
        self._stuck: float | None = None

    def ultimate_pa(self) -> float:
        """The equilibrium with the turbo running and no leak or vent."""
        c = self.cfg
        return c.base_pa + c.outgassing_pa_m3_s / c.pump_speed_m3_s

    def _loads(self, t: float) -> tuple[float, float]:
        """(leak gas load Pa m^3/s, vent conductance m^3/s) in force at `t`."""
        leak, vent = self.cfg.leak_pa_m3_s, 0.0
        for f in self._faults.active(CHAMBER_TARGET, t):
            if f.kind == "leak":
                leak += f.value
            elif f.kind == "vent":
                vent += f.value if f.value > 0.0 else self.cfg.vent_conductance_m3_s
        return leak, vent

    def advance(self, t: float, dt: float) -> None:
        """Integrate the gas balance from t to t + dt exactly, the pump speed held over the step."""
        c, p = self.cfg, self.pressure_pa
        leak, vent = self._loads(t)
        speed = c.pump_speed_m3_s if p <= c.crossover_pa else c.roughing_speed_m3_s
        k = (speed + vent) / c.volume_m3
        p_eq = (speed * c.base_pa + c.outgassing_pa_m3_s + leak + vent * c.atmosphere_pa) / (speed + vent)
        self.pressure_pa = p_eq + (p - p_eq) * math.exp(-k * dt)

    def read(self, t: float) -> GaugeSample:
        """What the gauge shows at `t`, with its faults."""
        c, true = self.cfg, self.pressure_pa
        faults = self._faults.active(GAUGE_TARGET, t)
        kinds = {f.kind for f in faults}
        if "dead" in kinds:
            return GaugeSample(t, "sensor_error", None, true)
        if "stuck" in kinds and self._stuck is not None:
            reading = self._stuck
        else:
            sigma = c.gauge_noise + sum(f.value for f in faults if f.kind == "noise")
            reading = true * (1.0 + sigma * float(self._rng.standard_normal()))
            reading += sum(f.value for f in faults if f.kind == "bias")
            reading = max(reading, 0.0)
        self._stuck = reading if "stuck" in kinds else None
        if reading < c.gauge_min_pa:
            return GaugeSample(t, "underrange", c.gauge_min_pa, true)
        if reading > c.gauge_max_pa:
            return GaugeSample(t, "overrange", c.gauge_max_pa, true)
        return GaugeSample(t, "ok", reading, true)
