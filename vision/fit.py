"""Least-squares geometry: the rigid fit of dots to the pattern, and the rotation centre.

All coordinates here are image pixels with y pointing *up* (x = u, y = -v), so a positive
angle is counter-clockwise as the camera looking up sees it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RigidFit:
    angle: float  # rad, rotation taking the template to the measurement
    translation: np.ndarray  # (2,), where the template origin lands
    residuals: np.ndarray  # (n,) px, per point
    scale: float = 1.0  # fitted only with `with_scale`

    @property
    def rms(self) -> float:
        return float(np.sqrt(np.mean(self.residuals**2))) if len(self.residuals) else 0.0


def rotation(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def rigid_fit(template: np.ndarray, measured: np.ndarray, weights: np.ndarray | None = None,
              with_scale: bool = False) -> RigidFit:
    """Weighted 2-D Procrustes (Kabsch): angle and translation minimising sum w |R t + c - m|^2.

    Closed form, so two points are enough and there is no iteration to diverge.  With
    ``with_scale`` a uniform scale is also fitted (used only to recognise the standard plate
    before its size in pixels is known); the residuals are then those of the scaled fit.
    """
    w = np.ones(len(template)) if weights is None else np.asarray(weights, float)
    w = w / w.sum()
    tc = w @ template
    mc = w @ measured
    a, b = template - tc, measured - mc
    cross = float(w @ (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]))
    dot = float(w @ (a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]))
    angle = math.atan2(cross, dot)
    r = rotation(angle)
    scale = math.hypot(cross, dot) / float(w @ (a**2).sum(axis=1)) if with_scale else 1.0
    translation = mc - scale * (r @ tc)
    residuals = np.linalg.norm(measured - (scale * (template @ r.T) + translation), axis=1)
    return RigidFit(angle, translation, residuals, scale)


def rotation_centre(angles: np.ndarray, translations: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Rotation centre from a turning rigid pattern.

    If the plate turns about a fixed axis c, the fitted translation of a template whose origin
    is offset o from the axis is ``c + R(angle) o``: linear in (c, o).  Returns (c, o, rms px).
    """
    n = len(angles)
    cos, sin = np.cos(angles), np.sin(angles)
    a = np.zeros((2 * n, 4))
    a[0::2, 0] = 1.0
    a[1::2, 1] = 1.0
    a[0::2, 2], a[0::2, 3] = cos, -sin
    a[1::2, 2], a[1::2, 3] = sin, cos
    sol, *_ = np.linalg.lstsq(a, translations.reshape(-1), rcond=None)
    rms = float(np.sqrt(np.mean((a @ sol - translations.reshape(-1)) ** 2)))
    return sol[:2], sol[2:], rms
