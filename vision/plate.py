"""The dot plate as the camera sees it: which colours, their hues, and the standard layout.

The standard plate (thesis Fig. 5-2; layout chosen in rig/camera.py because the thesis gives
none) has red, green, yellow and blue dots at the corners of a square, counter-clockwise about
SBF +Z from the +X corner.  Seen from below the order is mirrored, so in the camera's view
(y up) red sits at -45 deg, blue at +45, yellow at 135 and green at 225 from the plate's +X.
This layout fixes the zero of the camera angle when there is no calibration file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

HUE_RANGE = 180.0  # OpenCV 8-bit hue units


@dataclass(frozen=True)
class DotColour:
    name: str
    hue: float  # OpenCV hue (0..180) of the ink under neutral light
    nominal_azimuth_deg: float  # direction from the plate centre, camera view, plate +X = 0


STANDARD_DOTS: tuple[DotColour, ...] = (
    DotColour("red", 1.0, -45.0),
    DotColour("green", 66.0, 225.0),
    DotColour("yellow", 27.0, 135.0),
    DotColour("blue", 109.0, 45.0),
)


def hue_distance(h: float, centre: float) -> float:
    """Circular distance between two OpenCV hues."""
    d = abs(h - centre) % HUE_RANGE
    return min(d, HUE_RANGE - d)


def nominal_layout(dots: tuple[DotColour, ...] = STANDARD_DOTS) -> dict[str, tuple[float, float]]:
    """Unit-radius positions of the standard plate's dots at camera angle 0 (y up)."""
    return {
        d.name: (math.cos(math.radians(d.nominal_azimuth_deg)), math.sin(math.radians(d.nominal_azimuth_deg)))
        for d in dots
    }
