"""Attitude estimators beside the thesis UKF, driven by the gyros (dynamic model replacement, thesis 6.1.4).

The thesis UKF propagates its rate states with the rigid-body model and updates only with a full TRIAD quaternion,
so with sparse Sun fixes (the EM rotating) it has nothing to go on between them and fails to converge (5.2.3,
6.1.4). The thesis recommends replacing the dynamic model by the gyros and estimating their bias. Two such filters:

* ``dmr``: the thesis's recommendation: an error-state (multiplicative) Kalman filter whose attitude is propagated
  by the measured rates less the estimated gyro bias, with the bias as three more states, updated by each vector
  it has on its own: the Sun vector when the FSW declares it valid, the magnetometer every cycle, so a cycle without
  the Sun still corrects the tilt and the bias about x/y.
* ``mekf``: the well-known baseline (Lefferts, Markley and Shuster 1982; Markley 2003): the same gyro-driven
  error-state filter updated, like the UKF, only by the full TRIAD quaternion.

Both work on the FSW's processed sensors (gnc_process_ss, gnc_process_gyro, gnc_TRIAD of the port) and the lab
reference vectors of fswparam, in the FSW's conventions: quaternions scalar last, lab -> SBF, A(q) v_lab = v_sbf,
q' = 0.5 Omega(w) q, attitude errors as small body-frame rotations, q_true = dq(dtheta) (x) q_est with
A(p (x) q) = A(p) A(q).  The rate they report is the bias-corrected gyro smoothed by a
constant-rate model (the gyros' 0.14 deg/s noise is three times the procedures' 0.05 deg/s tolerance). Their noise figures come from the
sensors' data-sheet values of chapter 2 (`EstimatorParam`); the filters start from the FSW's initial estimate and,
while their attitude uncertainty is above 30 deg, take the first full TRIAD attitude as it is (first-fix
initialisation: linearising about an arbitrary start would only slow them down).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rig.dynamics import dcm

ESTIMATORS = ("ukf", "dmr", "mekf")   # ukf: the thesis's own filter in the FSW (rig/em/attitude_kf.py)


@dataclass(frozen=True)
class EstimatorParam:
    """Noise figures of the gyro-driven filters (per FSW cycle unless the unit says otherwise)."""

    gyro_noise_rad_s: float = math.radians(0.14)          # ADIS16251 white noise, RMS per sample (2.1.3)
    gyro_bias_sigma_rad_s: float = math.radians(0.3)      # turn-on bias spread the filter allows for (6.1.2)
    gyro_bias_drift_rad_s_per_sqrt_s: float = math.radians(1e-3)  # generous against the rig's 1e-4 deg/s/sqrt(s)
    sun_sigma_rad: float = math.radians(3.0)              # 1.85 deg typical, 3.5 deg max (2.1.2); edges (5.2.3)
    mag_sigma_rad: float = math.radians(1.5)              # 0.7 uT resolution of a ~50 uT field (2.1.1)
    triad_sigma_rad: float = math.radians(3.0)            # TRIAD attitude from the two vectors above
    attitude_sigma0_rad: float = math.radians(90.0)       # arbitrary initial estimate (5.2.1)
    first_fix_above_rad: float = math.radians(30.0)
    # The reported rate: the bias-corrected gyro smoothed by a constant-rate model whose rate wanders by this much
    # (rad/s^2 / sqrt(Hz)): ~1e-8 N m of unmodelled torque on the 2.2e-3 kg m^2 EM. Known thruster torque is fed in.
    rate_accel_sigma: float = 5e-6


def compose(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """p (x) q for scalar-last quaternions, with A(p (x) q) = A(p) A(q) (Markley's convention)."""
    pv, pw, qv, qw = p[:3], p[3], q[:3], q[3]
    return np.concatenate((pw * qv + qw * pv - np.cross(pv, qv), [pw * qw - pv @ qv]))


def small_rotation(dtheta: np.ndarray) -> np.ndarray:
    """The quaternion of the body-frame rotation vector `dtheta` (rad)."""
    angle = float(np.linalg.norm(dtheta))
    if angle < 1e-12:
        return np.array([*(0.5 * dtheta), 1.0]) / math.sqrt(1.0 + 0.25 * angle * angle)
    return np.concatenate((math.sin(0.5 * angle) / angle * dtheta, [math.cos(0.5 * angle)]))


def _cross_matrix(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class GyroDrivenFilter:
    """The error-state filter both `dmr` and `mekf` are: attitude propagated by the gyros, bias states, and an
    update by vectors (`vectors=True`) or by the TRIAD quaternion."""

    def __init__(self, name: str, q0: np.ndarray, sun_ref: np.ndarray, mag_ref: np.ndarray, vectors: bool,
                 param: EstimatorParam = EstimatorParam()):
        self.name, self.param, self.vectors = name, param, vectors
        self.q = np.asarray(q0, float) / np.linalg.norm(q0)
        self.bias = np.zeros(3)
        self.P = np.diag([param.attitude_sigma0_rad ** 2] * 3 + [param.gyro_bias_sigma_rad_s ** 2] * 3)
        self._sun_ref = np.asarray(sun_ref, float) / np.linalg.norm(sun_ref)
        self._mag_ref = np.asarray(mag_ref, float) / np.linalg.norm(mag_ref)
        self.updates = 0
        self.rate = np.zeros(3)                  # smoothed body rate (the reported one)
        self._rate_var = (10.0 * param.gyro_noise_rad_s) ** 2

    def _propagate(self, dt: float, w: np.ndarray) -> None:
        self.q = compose(small_rotation(w * dt), self.q)
        self.q /= np.linalg.norm(self.q)
        phi = np.eye(6)
        phi[:3, :3] -= _cross_matrix(w) * dt
        phi[:3, 3:] = -np.eye(3) * dt
        p = self.param
        q = np.diag([(p.gyro_noise_rad_s * dt) ** 2] * 3 + [p.gyro_bias_drift_rad_s_per_sqrt_s ** 2 * dt] * 3)
        self.P = phi @ self.P @ phi.T + q

    def _update(self, residual: np.ndarray, h: np.ndarray, r: np.ndarray) -> None:
        s = h @ self.P @ h.T + r
        k = np.linalg.solve(s, h @ self.P).T
        dx = k @ residual
        joseph = np.eye(6) - k @ h
        self.P = joseph @ self.P @ joseph.T + k @ r @ k.T
        self.q = compose(small_rotation(dx[:3]), self.q)
        self.q /= np.linalg.norm(self.q)
        self.bias = self.bias + dx[3:]
        self.updates += 1

    def _vector_update(self, measured: np.ndarray, reference: np.ndarray, sigma: float) -> None:
        b = measured / np.linalg.norm(measured)
        predicted = dcm(tuple(self.q)) @ reference      # type: ignore[arg-type]
        h = np.zeros((3, 6))
        h[:, :3] = _cross_matrix(predicted)
        self._update(b - predicted, h, np.eye(3) * sigma ** 2)

    def _smooth_rate(self, dt: float, measured: np.ndarray, accel: np.ndarray) -> None:
        """A constant-rate Kalman filter per axis on the bias-corrected gyro (the same gain for all three)."""
        self.rate = self.rate + accel * dt
        self._rate_var += self.param.rate_accel_sigma ** 2 * dt
        gain = self._rate_var / (self._rate_var + self.param.gyro_noise_rad_s ** 2)
        self.rate = self.rate + gain * (measured - self.rate)
        self._rate_var *= 1.0 - gain

    def cycle(self, dt: float, rates: np.ndarray, sun: np.ndarray | None, mag: np.ndarray,
              q_triad: np.ndarray | None, accel: np.ndarray = np.zeros(3)) -> tuple[np.ndarray, np.ndarray]:
        """`accel`: the angular acceleration the FSW commanded over the last cycle (M_tot / I), if known."""
        w = np.asarray(rates, float) - self.bias
        if dt > 0.0:
            self._propagate(dt, w)
        p = self.param
        if q_triad is not None and math.sqrt(np.trace(self.P[:3, :3]) / 3.0) > p.first_fix_above_rad:
            self.q = np.asarray(q_triad, float) / np.linalg.norm(q_triad)   # first fix: take it as it is
            self.P[:3, :3] = np.eye(3) * p.triad_sigma_rad ** 2
            self.P[:3, 3:] = self.P[3:, :3] = 0.0
        elif self.vectors:
            if np.linalg.norm(mag) > 0.0:
                self._vector_update(np.asarray(mag, float), self._mag_ref, p.mag_sigma_rad)
            if sun is not None:
                self._vector_update(np.asarray(sun, float), self._sun_ref, p.sun_sigma_rad)
        elif q_triad is not None:
            dq = compose(np.asarray(q_triad, float), np.array([*-self.q[:3], self.q[3]]))
            dq = dq if dq[3] >= 0.0 else -dq
            h = np.zeros((3, 6))
            h[:, :3] = np.eye(3)
            self._update(2.0 * dq[:3], h, np.eye(3) * p.triad_sigma_rad ** 2)
        self._smooth_rate(dt, np.asarray(rates, float) - self.bias, np.asarray(accel, float))
        return self.q.copy(), self.rate.copy()


def make_estimator(name: str, q0: np.ndarray, sun_ref: np.ndarray, mag_ref: np.ndarray,
                   param: EstimatorParam = EstimatorParam()) -> GyroDrivenFilter:
    """A gyro-driven estimator by name (`dmr` or `mekf`); the thesis UKF is the FSW's own (`ukf`)."""
    if name not in ("dmr", "mekf"):
        raise ValueError(f"unknown estimator {name!r}: expected one of {', '.join(ESTIMATORS)}")
    return GyroDrivenFilter(name, q0, sun_ref, mag_ref, vectors=name == "dmr", param=param)
