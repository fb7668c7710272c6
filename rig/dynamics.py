"""Rigid-body attitude dynamics of the EM: quaternion (scalar last, lab -> SBF) and SBF body rates, RK4.

Two modes. ``free``: full 3-DOF Euler equations, I w' = tau - w x I w, and q' = 0.5 Omega(w) q (the C listing's
0.5; A.50's pseudocode drops it). ``testbed``: the levitation balance allows rotation about SBF-Z only (5.1), so
the state is the angle about Z and its rate, I_zz w_z' = tau_z (the balance supplies whatever x/y constraint torque
is needed); the quaternion is built from the angle. Plain floats, not numpy: for 3-vectors the interpreter is
several times faster than numpy's per-call overhead, and the truth sim must run hundreds of times real time.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from bridge.attitude import quat_z, yaw
from bridge.messages import Quat

Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]
TorqueFn = Callable[[Quat, Vec3], Vec3]


def quat_normalize(q: Sequence[float]) -> Quat:
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def dcm(q: Quat) -> Mat3:
    """Attitude matrix A(q) with v_sbf = A v_lab (Markley's convention for a scalar-last quaternion)."""
    x, y, z, w = q
    return ((w * w + x * x - y * y - z * z, 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)),
            (2.0 * (x * y - w * z), w * w - x * x + y * y - z * z, 2.0 * (y * z + w * x)),
            (2.0 * (x * z + w * y), 2.0 * (y * z - w * x), w * w - x * x - y * y + z * z))


def to_body(q: Quat, v: Sequence[float]) -> Vec3:
    a = dcm(q)
    return (a[0][0] * v[0] + a[0][1] * v[1] + a[0][2] * v[2],
            a[1][0] * v[0] + a[1][1] * v[1] + a[1][2] * v[2],
            a[2][0] * v[0] + a[2][1] * v[1] + a[2][2] * v[2])


def to_lab(q: Quat, v: Sequence[float]) -> Vec3:
    a = dcm(q)
    return (a[0][0] * v[0] + a[1][0] * v[1] + a[2][0] * v[2],
            a[0][1] * v[0] + a[1][1] * v[1] + a[2][1] * v[2],
            a[0][2] * v[0] + a[1][2] * v[1] + a[2][2] * v[2])


def _matvec(m: Mat3, v: Sequence[float]) -> Vec3:
    return (m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
            m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
            m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2])


def _inverse(m: Sequence[Sequence[float]]) -> Mat3:
    (a, b, c), (d, e, f), (g, h, i) = m
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    if not det > 0.0:
        raise ValueError(f"inertia matrix must be positive definite (det = {det})")
    return (((e * i - f * h) / det, (c * h - b * i) / det, (b * f - c * e) / det),
            ((f * g - d * i) / det, (a * i - c * g) / det, (c * d - a * f) / det),
            ((d * h - e * g) / det, (b * g - a * h) / det, (a * e - b * d) / det))


class RigidBody:
    """The EM's attitude state, advanced one fixed step at a time by RK4 under a state-dependent torque."""

    def __init__(self, inertia: Sequence[Sequence[float]], testbed: bool, q: Sequence[float] = (0, 0, 0, 1),
                 w: Sequence[float] = (0.0, 0.0, 0.0)):
        self.inertia: Mat3 = tuple(tuple(float(v) for v in row) for row in inertia)  # type: ignore[assignment]
        self._inv = _inverse(self.inertia)
        self.testbed = testbed
        q = quat_normalize(q)
        if testbed:
            self._angle = yaw(q)
            self._wz = float(w[2])
        else:
            self._q = q
            self._w = (float(w[0]), float(w[1]), float(w[2]))

    @property
    def q(self) -> Quat:
        return quat_z(self._angle) if self.testbed else self._q

    @property
    def w(self) -> Vec3:
        return (0.0, 0.0, self._wz) if self.testbed else self._w

    @property
    def angle(self) -> float:
        """Unwrapped angle about SBF-Z in testbed mode (rad); the yaw of the attitude in free mode."""
        return self._angle if self.testbed else yaw(self._q)

    def angular_momentum_lab(self) -> Vec3:
        return to_lab(self.q, _matvec(self.inertia, self.w))

    def kinetic_energy(self) -> float:
        w = self.w
        h = _matvec(self.inertia, w)
        return 0.5 * (w[0] * h[0] + w[1] * h[1] + w[2] * h[2])

    def step(self, dt: float, torque: TorqueFn) -> None:
        if self.testbed:
            self._step_testbed(dt, torque)
        else:
            self._step_free(dt, torque)

    def _step_testbed(self, dt: float, torque: TorqueFn) -> None:
        k = dt / self.inertia[2][2]
        a0, w0 = self._angle, self._wz
        a1 = k * torque(quat_z(a0), (0.0, 0.0, w0))[2]
        a2 = k * torque(quat_z(a0 + 0.5 * dt * w0), (0.0, 0.0, w0 + 0.5 * a1))[2]
        a3 = k * torque(quat_z(a0 + 0.5 * dt * (w0 + 0.5 * a1)), (0.0, 0.0, w0 + 0.5 * a2))[2]
        a4 = k * torque(quat_z(a0 + dt * (w0 + 0.5 * a2)), (0.0, 0.0, w0 + a3))[2]
        # angle' = w: its RK4 stages are the stage rates w0, w0+a1/2, w0+a2/2, w0+a3.
        self._angle = a0 + dt * (6.0 * w0 + a1 + a2 + a3) / 6.0
        self._wz = w0 + (a1 + 2.0 * a2 + 2.0 * a3 + a4) / 6.0

    def _deriv(self, q: Quat, w: Vec3, torque: TorqueFn) -> tuple[Quat, Vec3]:
        x, y, z, s = q
        wx, wy, wz = w
        qd = (0.5 * (wz * y - wy * z + wx * s), 0.5 * (-wz * x + wx * z + wy * s),
              0.5 * (wy * x - wx * y + wz * s), -0.5 * (wx * x + wy * y + wz * z))
        h = _matvec(self.inertia, w)
        t = torque(q, w)
        net = (t[0] - (wy * h[2] - wz * h[1]), t[1] - (wz * h[0] - wx * h[2]), t[2] - (wx * h[1] - wy * h[0]))
        return qd, _matvec(self._inv, net)

    def _step_free(self, dt: float, torque: TorqueFn) -> None:
        q0, w0 = self._q, self._w

        def ahead(kq: Quat, kw: Vec3, f: float) -> tuple[Quat, Vec3]:
            return (tuple(a + f * b for a, b in zip(q0, kq)),  # type: ignore[return-value]
                    tuple(a + f * b for a, b in zip(w0, kw)))

        q1, w1 = self._deriv(q0, w0, torque)
        q2, w2 = self._deriv(*ahead(q1, w1, 0.5 * dt), torque)
        q3, w3 = self._deriv(*ahead(q2, w2, 0.5 * dt), torque)
        q4, w4 = self._deriv(*ahead(q3, w3, dt), torque)
        h6 = dt / 6.0
        self._q = quat_normalize([a + h6 * (b + 2.0 * c + 2.0 * d + e) for a, b, c, d, e in zip(q0, q1, q2, q3, q4)])
        self._w = tuple(a + h6 * (b + 2.0 * c + 2.0 * d + e)  # type: ignore[assignment]
                        for a, b, c, d, e in zip(w0, w1, w2, w3, w4))
