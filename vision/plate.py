"""The dot plate as the camera sees it: colours as contrast hues, their names, and the standard plate hint.

A dot's colour is measured as its *contrast* against the plate around it, channel by channel relative to the
plate, ``e = (dot - plate) / plate``, and its hue is the angle of ``e`` in the opponent plane
(``x = R - (G + B) / 2``, ``y = sqrt(3)/2 (G - B)``): 0 deg red, 60 yellow, 120 green, 180 cyan, 240 blue,
300 magenta.  Dividing by the plate cancels the lamp's colour and level (both multiply dot and plate alike), so
the hue of an ink dot on a white card, of a sticker on dark metal under a warm lamp and of an LED is each stable
where it matters: from frame to frame.  The hues a plate carries are learnt from footage (`vision.learn`).

The standard plate (thesis Fig. 5-2; layout chosen in rig/camera.py because the thesis gives none) has red,
green, yellow and blue dots at the corners of a square, counter-clockwise about SBF +Z from the +X corner.  Seen
from below the order is mirrored, so in the camera's view (y up) red sits at -45 deg, blue at +45, yellow at 135
and green at 225 from the plate's +X.  It is only a hint: a plate that shows it is tracked from its first frame
with the standard zero; any other plate is learnt.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

# Names for contrast hues, by the nearest of these (what ink, stickers and LEDs of that name measure as).
HUE_NAMES = ((0.0, "red"), (30.0, "orange"), (55.0, "yellow"), (90.0, "lime"), (130.0, "green"), (185.0, "cyan"),
             (222.0, "blue"), (265.0, "violet"), (305.0, "magenta"), (340.0, "pink"))


@dataclass(frozen=True)
class DotColour:
    name: str
    hue_deg: float  # contrast hue against the plate (see module doc)
    nominal_azimuth_deg: float = 0.0  # standard plate only: direction from its centre, camera view, +X = 0


STANDARD_DOTS: tuple[DotColour, ...] = (
    DotColour("red", 0.0, -45.0),
    DotColour("green", 128.0, 225.0),
    DotColour("yellow", 58.0, 135.0),
    DotColour("blue", 222.0, 45.0),
)
STANDARD_HUE_TOLERANCE_DEG = 35.0


def hue_distance(a: float, b: float) -> float:
    """Circular distance between two hues, deg."""
    d = abs(a - b) % 360.0
    return min(d, 360.0 - d)


def hue_name(hue_deg: float) -> str:
    return min(HUE_NAMES, key=lambda c: hue_distance(hue_deg, c[0]))[1]


def unique_names(hues: list[float]) -> list[str]:
    """A name per hue; two dots in one bin are told apart by a suffix (blue, blue-2)."""
    names: list[str] = []
    for h in hues:
        base, k = hue_name(h), 1
        name = base
        while name in names:
            k += 1
            name = f"{base}-{k}"
        names.append(name)
    return names


def hue_tolerance(hues: list[float], cap: float = 25.0) -> float:
    """How far a dot's hue may wander before it is another dot's: under half the closest pair's separation."""
    seps = [hue_distance(a, b) for i, a in enumerate(hues) for b in hues[i + 1:]]
    return min([cap] + [0.45 * s for s in seps])


def nominal_layout(dots: tuple[DotColour, ...] = STANDARD_DOTS) -> dict[str, tuple[float, float]]:
    """Unit-radius positions of the standard plate's dots at camera angle 0 (y up)."""
    return {
        d.name: (math.cos(math.radians(d.nominal_azimuth_deg)), math.sin(math.radians(d.nominal_azimuth_deg)))
        for d in dots
    }
