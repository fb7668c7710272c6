"""Torques the rig puts on the EM besides the thrusters (5.1, 6.1.4: air and magnetic forces the UKF ignores).

* air drag outside the chamber: viscous -c w and quadratic -k w|w| per body axis; none in vacuum;
* the balance's magnetic alignment: a restoring torque k (z_sbf x z_lab) and damping -d w on x/y (free mode; in
  testbed mode the constraint already holds x/y at zero);
* the balance's yaw stiffness: -k sin(angle - equilibrium) about Z (both modes; 0 by default);
* a constant residual torque (body frame), e.g. from field inhomogeneity or cable stiffness;
* a random-walk torque per axis, Wiener increments of ``random_walk_Nm_per_sqrt_s`` sqrt(dt) each step.
"""
from __future__ import annotations

import math

import numpy as np

from rig.config import DisturbanceConfig
from bridge.attitude import yaw
from rig.dynamics import Quat, Vec3


class RigDisturbances:
    def __init__(self, cfg: DisturbanceConfig, rng: np.random.Generator, axes: int = 3):
        """``axes`` = 1 drives the random walk about Z only (testbed mode), saving two draws per step."""
        self.cfg = cfg
        self._rng = rng
        self._axes = axes
        self._c = 0.0 if cfg.vacuum else cfg.air_viscous_Nms
        self._k = 0.0 if cfg.vacuum else cfg.air_quadratic_Nms2
        self._walk = [0.0, 0.0, 0.0]
        self._yaw_k = cfg.yaw_stiffness_Nm_rad
        self._yaw_eq = math.radians(cfg.yaw_equilibrium_deg)

    def advance(self, dt: float) -> None:
        """Move the random-walk torque on by one step (held constant within the step)."""
        s = self.cfg.random_walk_Nm_per_sqrt_s * math.sqrt(dt)
        if s == 0.0:
            return
        if self._axes == 1:
            self._walk[2] += s * float(self._rng.standard_normal())
        else:
            d = self._rng.standard_normal(3)
            for i in range(3):
                self._walk[i] += s * float(d[i])

    def torque(self, q: Quat, w: Vec3) -> Vec3:
        r, c, k, walk = self.cfg.residual_torque_Nm, self._c, self._k, self._walk
        tx = r[0] + walk[0] - c * w[0] - k * w[0] * abs(w[0])
        ty = r[1] + walk[1] - c * w[1] - k * w[1] * abs(w[1])
        tz = r[2] + walk[2] - c * w[2] - k * w[2] * abs(w[2])
        if self._yaw_k:
            tz -= self._yaw_k * math.sin(yaw(q) - self._yaw_eq)
        if q[0] != 0.0 or q[1] != 0.0 or w[0] != 0.0 or w[1] != 0.0:
            # Lab vertical in SBF is the third column of A(q): (2(xz - wy), 2(yz + wx), .); z_sbf x that.
            x, y, z, s = q
            ks, kd = self.cfg.magnetic_stiffness_Nm_rad, self.cfg.magnetic_damping_Nms
            tx += ks * -2.0 * (y * z + s * x) - kd * w[0]
            ty += ks * 2.0 * (x * z - s * y) - kd * w[1]
        return (tx, ty, tz)
