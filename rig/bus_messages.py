"""The rig's samples as bridge messages: one conversion, for the rig node (rig/node.py) and the in-process loop of
the campaigns (sessions/loop.py), so the two cannot come to publish different things for the same step.

`t0` moves a sample's simulation time onto the testbed clock (0 in fast mode and in the loop, the Unix time of the
rig's start in real time); `source` says whose value it is ("hw" for a fitted face's own reading, else "sim").
"""

from __future__ import annotations

import math

from bridge import messages as m
from rig.chamber import GaugeSample
from rig.lamp import LampState
from rig.faults import Reading
from rig.sensors import SensorReading
from rig.truth import TruthSample

_DEG = 180.0 / math.pi


def reading(r: SensorReading, t: float, value: Reading, source: str = "sim"
            ) -> m.SunSensor | m.Gyro | m.Magnetometer:
    """A sensor reading at testbed time `t` (`value`: the reading, or its clean value standing in for it)."""
    if r.kind == "sun":
        return m.SunSensor(t=t, source=source, face=r.face, voltage_mv=value)
    if r.kind == "gyro":
        return m.Gyro(t=t, source=source, face=r.face, rate_rad_s=value, saturated=r.saturated)
    return m.Magnetometer(t=t, source="sim", b_tesla=value)  # the rig's field exists only in the simulation


def truth(s: TruthSample, t0: float = 0.0) -> m.TruthAttitude:
    return m.TruthAttitude(t=t0 + s.t, source="sim", q=s.q, w=s.w, angle_deg=s.angle_rad * _DEG,
                           rate_deg_s=s.w[2] * _DEG)


def lamp(la: LampState, t0: float = 0.0) -> m.Lamp:
    return m.Lamp(t=t0 + la.t, source="sim", position_m=la.position_m, on=la.on, intensity=la.intensity,
                  azimuth_deg=la.azimuth_deg)


def pressure(g: GaugeSample, gauge: str, t0: float = 0.0) -> m.ChamberPressure:
    """The simulated chamber's gauge reading (`gauge`: the gauge's kind, rig config [chamber] gauge)."""
    return m.ChamberPressure(t=t0 + g.t, source="sim", gauge=gauge, status=g.status,  # type: ignore[arg-type]
                             pressure_pa=g.pressure_pa)
