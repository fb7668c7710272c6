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
        self._anchor = LampState(0.0, cfg.on, cfg.intensity, cfg.azimuth_deg, cfg.elevation_deg, cfg.distance_m,
                                 cfg.path_rate_deg_s)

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
        if intensity is not None and not intensity >= 0.0:
            raise ValueError(f"lamp intensity must be >= 0, got {intensity}")
        if distance_m is not None and not distance_m > 0.0:
            raise ValueError(f"lamp distance_m must be > 0, got {distance_m}")
        if azimuth_deg is not None and not math.isfinite(azimuth_deg):
            raise ValueError(f"lamp azimuth_deg must be finite, got {azimuth_deg}")
        if path_rate_deg_s is not None and not math.isfinite(path_rate_deg_s):
            raise ValueError(f"lamp path_rate_deg_s must be finite, got {path_rate_deg_s}")
        if elevation_deg is not None and not -90.0 <= elevation_deg <= 90.0:
            raise ValueError(f"lamp elevation_deg must be in -90..90, got {elevation_deg}")
        self._anchor = LampState(
            t, now.on if on is None else on, now.intensity if intensity is None else intensity,
            now.azimuth_deg if azimuth_deg is None else azimuth_deg,
            now.elevation_deg if elevation_deg is None else elevation_deg,
            now.distance_m if distance_m is None else distance_m,
            now.path_rate_deg_s if path_rate_deg_s is None else path_rate_deg_s)
        return self.state(t)
