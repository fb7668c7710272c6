"""The lamp standing in for the Sun: about 1 m away in the horizontal plane, aimed at the rotation axis (5.1.4).

Its azimuth may advance at a constant rate, the circular path of the sun-tracking procedure (5.3.4). A command
re-anchors the path at the time it arrives, so the lamp never jumps unless the command moves it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from bridge.attitude import wrap
from rig.config import LampConfig
from rig.dynamics import Vec3

# The model's own validity limits (finite, the lamp outside the EM): a bus command is held to LampCommand's tighter
# declared ranges before it gets here.
MIN_DISTANCE_M = 0.1
MAX_DISTANCE_M = 1.0e3
MAX_INTENSITY = 1.0e3
MAX_RATE_DEG_S = 1.0e3


@dataclass(frozen=True)
class LampState:
    t: float
    on: bool
    intensity: float
    azimuth_deg: float
    elevation_deg: float
    distance_m: float
    path_rate_deg_s: float

    @property
    def position_m(self) -> Vec3:
        """Lamp position in the lab frame, origin on the rotation axis at the EM's centre."""
        az, el = math.radians(self.azimuth_deg), math.radians(self.elevation_deg)
        return (self.distance_m * math.cos(el) * math.cos(az), self.distance_m * math.cos(el) * math.sin(az),
                self.distance_m * math.sin(el))


class Lamp:
    def __init__(self, cfg: LampConfig):
        self._anchor = LampState(0.0, cfg.on, 0.0, 0.0, 0.0, 1.0, 0.0)
        self.command(0.0, on=cfg.on, intensity=cfg.intensity, azimuth_deg=cfg.azimuth_deg,
                     elevation_deg=cfg.elevation_deg, distance_m=cfg.distance_m, path_rate_deg_s=cfg.path_rate_deg_s)

    def state(self, t: float) -> LampState:
        a = self._anchor
        az = a.azimuth_deg + a.path_rate_deg_s * (t - a.t)
        return LampState(t, a.on, a.intensity, wrap(az, 360.0), a.elevation_deg, a.distance_m,
                         a.path_rate_deg_s)

    def command(self, t: float, *, on: bool | None = None, intensity: float | None = None,
                azimuth_deg: float | None = None, elevation_deg: float | None = None,
                distance_m: float | None = None, path_rate_deg_s: float | None = None) -> LampState:
        """Change what is given, keep the rest; raises ValueError on an impossible value."""
        now = self.state(t)
        # Finite and physical, whoever asks (a bus command is range-checked on decode already, a config is not):
        # an infinite intensity or a lamp at the EM's centre would overflow or divide by zero in the sun sensors.
        for name, value, ok in (("intensity", intensity, lambda v: 0.0 <= v <= MAX_INTENSITY),
                                ("distance_m", distance_m, lambda v: MIN_DISTANCE_M <= v <= MAX_DISTANCE_M),
                                ("azimuth_deg", azimuth_deg, math.isfinite),
                                ("path_rate_deg_s", path_rate_deg_s, lambda v: abs(v) <= MAX_RATE_DEG_S),
                                ("elevation_deg", elevation_deg, lambda v: -90.0 <= v <= 90.0)):
            if value is not None and not ok(value):
                raise ValueError(f"lamp {name} {value!r} is out of range")
        self._anchor = LampState(
            t, now.on if on is None else on, now.intensity if intensity is None else intensity,
            now.azimuth_deg if azimuth_deg is None else azimuth_deg,
            now.elevation_deg if elevation_deg is None else elevation_deg,
            now.distance_m if distance_m is None else distance_m,
            now.path_rate_deg_s if path_rate_deg_s is None else path_rate_deg_s)
        return self.state(t)
