"""The testbed's attitude toolkit: the one place for the quaternion about Z, yaw, angle wrap, attitude error and
"converged", for every layer (the rig, vision, sessions, the dashboard). The virtual EM's flight software keeps its
own port of the thesis C (rig/em/quat.py): that is the FSW under test, not the testbed's arithmetic.

Conventions (thesis 3.1, design notes): quaternions scalar last (x, y, z, w), lab (the thesis's ECI) to SBF, so
that v_sbf = A(q) v_lab with A Markley's attitude matrix; angles in radians. The error of an attitude `q` from a
reference `q_ref` is the rotation conj(q_ref) (x) q (Hamilton product), the form of the thesis FSW's control error
q_err = conj(q_cmd) (x) q: positive about +SBF-Z when `q` has turned further about +Z than `q_ref`. So an estimate's
error is "estimate minus truth", and a control error is "attitude minus command", as the thesis's PID law sees it.

Every function takes one quaternion (4 numbers) or an N x 4 numpy array, and returns a float or an array to match.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from bridge.messages import Quat


def quat_z(angle_rad: float) -> Quat:
    """The lab -> SBF quaternion of the body turned by `angle_rad` about the vertical (lab Z = SBF-Z)."""
    return (0.0, 0.0, math.sin(0.5 * angle_rad), math.cos(0.5 * angle_rad))


def _out(a: np.ndarray) -> Any:
    return float(a) if a.ndim == 0 else a


def _parts(q: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    x, y, z, w = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return x, y, z, w


def yaw(q: Any) -> Any:
    """The azimuth of SBF-X in the lab, from lab X towards lab Y (rad, -pi..pi): the rig's one degree of freedom,
    still meaningful when the body tilts (3-DOF simulation). For a quaternion about Z it is the angle turned.
    One quaternion is done in plain floats (the truth sim calls this every step; numpy's per-call cost is not)."""
    many = isinstance(q, np.ndarray) and q.ndim > 1
    x, y, z, w = _parts(q) if many else q
    atan2 = np.arctan2 if many else math.atan2
    return atan2(2.0 * (x * y + w * z), w * w + x * x - y * y - z * z)


def wrap(angle: Any, period: float = 2.0 * math.pi) -> Any:
    """An angle (or a difference of two) folded into [-period/2, period/2): period 360 for degrees."""
    half = 0.5 * period
    return _out((np.asarray(angle, dtype=float) + half) % period - half)


def attitude_error(q: Any, q_ref: Any) -> Any:
    """The signed rotation angle (rad) of conj(q_ref) (x) q: its size is the smallest rotation between the two
    attitudes (thesis Fig. 5-6, tilt included; q and -q are one attitude), its sign that of the rotation's
    component about SBF-Z (positive: `q` is ahead of `q_ref` about +Z)."""
    x1, y1, z1, w1 = _parts(q_ref)
    x2, y2, z2, w2 = _parts(q)
    w = w1 * w2 + x1 * x2 + y1 * y2 + z1 * z2
    x = w1 * x2 - x1 * w2 - y1 * z2 + z1 * y2
    y = w1 * y2 - y1 * w2 - z1 * x2 + x1 * z2
    z = w1 * z2 - z1 * w2 - x1 * y2 + y1 * x2
    angle = 2.0 * np.arctan2(np.sqrt(x * x + y * y + z * z), np.abs(w))
    about_z = np.where(w >= 0.0, z, -z)
    return _out(np.where(about_z < 0.0, -angle, angle))


def converged_s(t: Any, ok: Any, t0: float = 0.0) -> float | None:
    """Time after `t0` from which every later sample is `ok` (a boolean per sample of the times `t`) to the end of
    the record; None if the last sample is not, or there are none. "Converged" for the procedures' checks and the
    analysis alike: e.g. `converged_s(t, abs(err) < tol, t0)` (a NaN error is never below a tolerance)."""
    t, ok = np.asarray(t, dtype=float), np.asarray(ok, dtype=bool)
    if t.size == 0 or not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    start = t[bad[-1] + 1] if bad.size else t[0]
    return float(max(0.0, start - t0))
