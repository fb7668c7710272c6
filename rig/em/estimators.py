"""Attitude estimators beside the thesis UKF, driven by the gyros (dynamic model replacement, thesis 6.1.4).

The thesis UKF propagates its rate states with the rigid-body model and updates only with a full TRIAD quaternion,
so with sparse Sun fixes (the EM rotating) it has nothing to go on between them and fails to converge (5.2.3,
6.1.4). The thesis recommends an error-state filter in which the gyros replace the dynamic model and their bias is
estimated. Two such filters:

* ``dmr``: the thesis's recommendation: states attitude error, body rate and gyro bias; the rate a random walk
  (no inertia, no torque model beyond the commanded M_tot / I) that the gyros measure every cycle with their bias;
  updated by the magnetometer and by the direction of the read faces' ambient-corrected photodiode voltages
  (`SunPhotodiodes`: no threshold, a point-source lamp, each face at its register's sample time).
* ``mekf``: the well-known baseline (Lefferts, Markley and Shuster 1982; Markley 2003): states attitude error and
  gyro bias, the attitude integrated from each gyro sample less the bias, updated like the UKF only by the FSW's
  TRIAD quaternion (its thresholded sun vector); its reported rate is the bias-corrected gyro smoothed by a
  constant-rate model.

Conventions are the FSW's: quaternions scalar last, lab -> SBF, A(q) v_lab = v_sbf, attitude errors as small
body-frame rotations, q_true = dq(dtheta) (x) q_est with A(p (x) q) = A(p) A(q). Noise figures come from the
sensors' data-sheet values of chapter 2 (`EstimatorParam`, each with its source and reason); the filters start from
the FSW's initial estimate and, while their attitude uncertainty is above 30 deg, take the first full TRIAD attitude
as it is (first-fix initialisation: linearising about an arbitrary start would only slow them down).
rig/em/README.md "Estimators beside the thesis UKF" has the model written out, and why.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from bridge.em_model import FACE_NORMALS, N_FACES
from rig.dynamics import dcm
from rig.em.estimator_names import ESTIMATORS

_NORMALS = np.array(FACE_NORMALS)


@dataclass(frozen=True)
class EstimatorParam:
    """Noise figures of the gyro-driven filters (per FSW cycle unless the unit says otherwise)."""

    gyro_noise_rad_s: float = math.radians(0.14)          # ADIS16251 white noise, RMS per sample (2.1.3)
    gyro_bias_sigma_rad_s: float = math.radians(0.3)      # turn-on bias spread the filter allows for (6.1.2)
    gyro_bias_drift_rad_s_per_sqrt_s: float = math.radians(1e-3)  # generous against the rig's 1e-4 deg/s/sqrt(s)
    mag_sigma_rad: float = math.radians(1.5)              # 0.7 uT resolution of a ~50 uT field (2.1.1)
    triad_sigma_rad: float = math.radians(3.0)            # the FSW's TRIAD attitude (mekf's measurement)
    attitude_sigma0_rad: float = math.radians(90.0)       # arbitrary initial estimate (5.2.1)
    first_fix_above_rad: float = math.radians(30.0)
    # After the first fix: the FSW's TRIAD is this far off at worst on the rig (its sun vector carries the 12 mV
    # ambient bias, 0.29 of C, and a single lit face snaps it to the face normal: 5.2.3; rig/em/README.md).
    first_fix_sigma_rad: float = math.radians(20.0)
    # The body rate's random walk (rad/s^2 / sqrt(Hz)): dmr's rate state and mekf's smoother of the reported rate.
    # ~1e-8 N m of unmodelled torque (air drag, magnetic forces: 6.1.4) on the 2.2e-3 kg m^2 EM; the commanded
    # thruster torque is fed in.
    rate_accel_sigma: float = 5e-6
    # --- dmr's photodiode model (SunPhotodiodes) ---
    # Per-face signal noise: 1 mV of photodiode noise (1.85 deg typical at 45 deg off normal with C = 42 mV, 2.1.2)
    # and the 10-bit ADC over 3.3 V (3.2 mV steps, "highly quantised", 6.1.2: 0.93 mV RMS) ...
    photodiode_noise_mV: float = 1.4
    # ... growing for a lit face from 30 deg off normal (6.1.2: unusable beyond ~30 deg) by up to this at 90 deg.
    offnormal_noise_mV: float = 4.0
    offnormal_start_deg: float = 30.0
    # Ambient light each face reads in the dark (Fig. 2-4: ~12 mV), learnt per face from then on: the mean of the
    # readings of a face turned away from the lamp (predicted cosine below -dark_cos) over ~ambient_window cycles.
    ambient_mV: float = 12.0
    dark_cos: float = 0.2
    ambient_window: int = 100
    # The lamp counts as seen when the read faces' ambient-corrected signals sum to a vector this long (5 sigma).
    sun_floor_mV: float = 10.0
    # How old each register is when the FSW reads it (measured on recorded sessions: sessions/README.md). The EM's
    # own sensors: the newest 10 Hz sample before the cycle instant (rig/em/computer.py SensorLatch), 0.1 s; a
    # channel the testbed injects: the sample of the cycle instant itself, delivered before the cycle runs. Each
    # face's signal is predicted at its own sample time, the estimate turned back by the rate (0.5 deg at 5 deg/s).
    sensor_age_s: float = 0.1
    injected_age_s: float = 0.0


def compose(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """p (x) q for scalar-last quaternions, with A(p (x) q) = A(p) A(q) (Markley's convention)."""
    p, q = np.asarray(p, float), np.asarray(q, float)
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


class SunPhotodiodes:
    """The measurement model of the six photodiodes (2.1.2) for a lamp at a known place, with no threshold.

    Face f reads V_f = a_f + C g_f(q) + noise, g_f = (n_f . d_f / |d_f|) / |d_f|^2 for cos > 0 (else 0), where
    d_f = A(q) p_lamp - h n_f is the lamp seen from the photodiode at the face's centre (h: half the cube's side): a
    point source 1 m away, not the Sun at infinity, so each face has its own direction and inverse-square distance
    (up to 1.4 deg and 10 % between neighbours on the rig). The measurement is the direction of
    sum_f (V_f - a_f) n_f over the faces that carry a reading (and do not face away from the lamp: those add only
    noise), against the same sum of g_f: the unknown gain C (lamp intensity, the motion blur of 6.1.2) and the light
    lost at the edge two lit faces share (5.2.3) scale both faces alike and cancel, which a threshold on each
    component (the FSW's) cannot do. A face without a reading is left out of both sums, so one lit face among
    unread neighbours gives no azimuth, as it should."""

    def __init__(self, lamp_lab_m: np.ndarray, face_offset_m: float, param: EstimatorParam):
        self.lamp_lab = np.asarray(lamp_lab_m, float)
        self.h, self.param = float(face_offset_m), param
        self.ambient = np.full(N_FACES, param.ambient_mV)
        self._dark_n = np.zeros(N_FACES)

    def signals(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per face at attitude q: g_f (1/m^2, without C) and cos(beta_f)."""
        d = dcm(tuple(q)) @ self.lamp_lab - self.h * _NORMALS                  # type: ignore[arg-type]
        r = np.linalg.norm(d, axis=1)
        cos = np.einsum("ij,ij->i", _NORMALS, d) / r
        return np.where(cos > 0.0, cos / r ** 2, 0.0), cos

    def direction(self, q: np.ndarray, w: np.ndarray, read: np.ndarray, injected: np.ndarray) -> np.ndarray:
        """The predicted unit direction at estimate q and rate w: each face at its register's sample time."""
        p = self.param
        own = self.signals(compose(small_rotation(-w * p.sensor_age_s), q))[0]
        inj = self.signals(compose(small_rotation(-w * p.injected_age_s), q))[0]
        v = (np.where(injected, inj, own) * read) @ _NORMALS
        n = np.linalg.norm(v)
        return v / n if n > 0.0 else v

    def learn_ambient(self, sun_mV: np.ndarray, read: np.ndarray, q: np.ndarray) -> None:
        """Faces turned away from the lamp read their ambient light alone: a running mean of those readings."""
        dark = read & (self.signals(q)[1] < -self.param.dark_cos)
        self._dark_n[dark] = np.minimum(self._dark_n[dark] + 1, self.param.ambient_window)
        self.ambient[dark] += (sun_mV[dark] - self.ambient[dark]) / self._dark_n[dark]

    def measurement(self, sun_mV: np.ndarray, read: np.ndarray, q: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray] | None:
        """The measured unit direction and its covariance (from each read face's noise, larger off normal, at the
        estimate q), or None when the lamp is not seen."""
        p = self.param
        v = ((np.asarray(sun_mV, float) - self.ambient) * read) @ _NORMALS
        n = float(np.linalg.norm(v))
        if n < p.sun_floor_mV:
            return None
        y = v / n
        cos = np.clip(self.signals(q)[1], -1.0, 1.0)
        off = np.clip((np.degrees(np.arccos(cos)) - p.offnormal_start_deg) / (90.0 - p.offnormal_start_deg), 0.0, 1.0)
        var = np.where(cos > 0.0, p.photodiode_noise_mV ** 2 + (p.offnormal_noise_mV * off) ** 2,
                       p.photodiode_noise_mV ** 2) * read
        cov_v = (_NORMALS.T * var) @ _NORMALS
        j = (np.eye(3) - np.outer(y, y)) / n                 # d(v / |v|) / dv
        # plus one face's noise in every direction: it keeps the update well posed along y (no information there)
        # and about an axis no read face measures (the EM alone: no face along Y lit)
        return y, j @ cov_v @ j.T + np.eye(3) * (p.photodiode_noise_mV / n) ** 2


class GyroDrivenFilter:
    """The error-state filter both `dmr` and `mekf` are: the attitude error and the gyro bias as states, the
    attitude carried by the gyros, and an update by the photodiodes (`sun` given: dmr) or by the TRIAD quaternion
    (mekf).

    mekf (`rate_state` False) is the textbook form: the attitude integrated from each gyro sample less the bias,
    states [dtheta, db]. dmr (`rate_state` True) also carries the body rate as a state, [dtheta, dw, db]: a random
    walk (`rate_accel_sigma`, plus the commanded acceleration M_tot / I when known) that the gyros measure every
    cycle with their bias, w_gyro = w + b + v. No inertia and no torque model enter: the gyros still replace the
    dynamics (6.1.4), but the 2 Hz FSW reads one 10 Hz gyro sample per cycle, and integrating that one sample over
    0.5 s walks the attitude 0.07 deg per cycle (0.14 deg/s of noise), more than the sparse sun fixes can undo
    within the procedures' 1 deg; with the rate as a state the gyro noise averages out over many cycles."""

    def __init__(self, name: str, q0: np.ndarray, mag_ref: np.ndarray, sun: SunPhotodiodes | None,
                 param: EstimatorParam = EstimatorParam(), rate_state: bool = False):
        self.name, self.param, self.sun = name, param, sun
        self.q = np.asarray(q0, float) / np.linalg.norm(q0)
        self.bias = np.zeros(3)
        self.rate = np.zeros(3)                  # the reported body rate (dmr: the rate state)
        self.rate_state = rate_state
        n = 9 if rate_state else 6
        self._b = slice(n - 3, n)                # the bias states; the rate states are 3:6 with rate_state
        sig = [param.attitude_sigma0_rad] * 3 + [10.0 * param.gyro_noise_rad_s] * (3 if rate_state else 0) + \
            [param.gyro_bias_sigma_rad_s] * 3
        self.P = np.diag(np.square(sig))
        self._mag_ref = np.asarray(mag_ref, float) / np.linalg.norm(mag_ref)
        self._rate_var = (10.0 * param.gyro_noise_rad_s) ** 2   # mekf's smoother of the reported rate
        self._started = False

    def rate_covariance(self) -> np.ndarray:
        """The covariance of the reported body rate (rad/s)^2."""
        return self.P[3:6, 3:6].copy() if self.rate_state else np.eye(3) * self._rate_var

    def _sigma_att(self) -> float:
        return math.sqrt(np.trace(self.P[:3, :3]) / 3.0)

    def _propagate(self, dt: float, w: np.ndarray, accel: np.ndarray) -> None:
        """Attitude turned by `w` over dt; the error covariance with it (dmr: the rate error turns it too)."""
        self.q = compose(small_rotation(w * dt), self.q)
        self.q /= np.linalg.norm(self.q)
        p, n = self.param, self.P.shape[0]
        phi = np.eye(n)
        phi[:3, :3] -= _cross_matrix(w) * dt
        q = np.zeros(n)
        if self.rate_state:
            phi[:3, 3:6] = np.eye(3) * dt
            self.rate = self.rate + accel * dt
            q[3:6] = p.rate_accel_sigma ** 2 * dt
        else:
            phi[:3, self._b] = -np.eye(3) * dt
            q[:3] = (p.gyro_noise_rad_s * dt) ** 2
        q[self._b] = p.gyro_bias_drift_rad_s_per_sqrt_s ** 2 * dt
        self.P = phi @ self.P @ phi.T + np.diag(q)

    def _update(self, residual: np.ndarray, h: np.ndarray, r: np.ndarray) -> None:
        s = h @ self.P @ h.T + r
        k = np.linalg.solve(s, h @ self.P).T
        dx = k @ residual
        joseph = np.eye(self.P.shape[0]) - k @ h
        self.P = joseph @ self.P @ joseph.T + k @ r @ k.T
        self.q = compose(small_rotation(dx[:3]), self.q)
        self.q /= np.linalg.norm(self.q)
        if self.rate_state:
            self.rate = self.rate + dx[3:6]
        self.bias = self.bias + dx[self._b]

    def _gyro_update(self, rates: np.ndarray) -> None:
        """dmr: the processed gyros measure the rate plus the bias."""
        h = np.zeros((3, 9))
        h[:, 3:6] = h[:, 6:9] = np.eye(3)
        self._update(rates - self.rate - self.bias, h, np.eye(3) * self.param.gyro_noise_rad_s ** 2)

    def _mag_update(self, measured: np.ndarray) -> None:
        b = measured / np.linalg.norm(measured)
        predicted = dcm(tuple(self.q)) @ self._mag_ref      # type: ignore[arg-type]
        h = np.zeros((3, self.P.shape[0]))
        h[:, :3] = _cross_matrix(predicted)
        self._update(b - predicted, h, np.eye(3) * self.param.mag_sigma_rad ** 2)

    def _sun_update(self, sun_mV: np.ndarray, read: np.ndarray, injected: np.ndarray, w: np.ndarray) -> None:
        """The photodiode direction against its prediction (each face at its sample time); the Jacobian by central
        differences of the model."""
        sun = self.sun
        assert sun is not None
        read = read & (sun.signals(self.q)[1] >= -self.param.dark_cos)   # a face turned away adds only noise
        meas = sun.measurement(sun_mV, read, self.q)
        if meas is None:
            return
        y, r = meas
        predicted = sun.direction(self.q, w, read, injected)
        if not predicted.any():
            return
        h = np.zeros((3, self.P.shape[0]))
        eps = 1e-4
        for i in range(3):
            step = np.zeros(3)
            step[i] = eps
            h[:, i] = (sun.direction(compose(small_rotation(step), self.q), w, read, injected)
                       - sun.direction(compose(small_rotation(-step), self.q), w, read, injected)) / (2 * eps)
        self._update(y - predicted, h, r)

    def _smooth_rate(self, dt: float, measured: np.ndarray, accel: np.ndarray) -> None:
        """mekf's reported rate: a constant-rate Kalman filter per axis on the bias-corrected gyro."""
        self.rate = self.rate + accel * dt
        self._rate_var += self.param.rate_accel_sigma ** 2 * dt
        gain = self._rate_var / (self._rate_var + self.param.gyro_noise_rad_s ** 2)
        self.rate = self.rate + gain * (measured - self.rate)
        self._rate_var *= 1.0 - gain

    def cycle(self, dt: float, rates: np.ndarray, mag: np.ndarray, q_triad: np.ndarray | None,
              sun_mV: np.ndarray | None = None, read_faces: Iterable[int] = (), injected_faces: Iterable[int] = (),
              accel: np.ndarray = np.zeros(3)) -> tuple[np.ndarray, np.ndarray]:
        """One FSW cycle: `rates` the FSW's processed gyros, `mag` the field, `q_triad` the FSW's TRIAD attitude
        (None without a valid sun vector), `sun_mV` the six sun-sensor registers, `read_faces` the faces whose
        register holds a reading and `injected_faces` those of them the testbed injects (dmr), `accel` the
        angular acceleration the FSW commanded over the last cycle (M_tot / I), if known. Returns the attitude and
        body-rate estimates."""
        rates, accel = np.asarray(rates, float), np.asarray(accel, float)
        if self.rate_state and not self._started:
            self.rate = rates - self.bias                    # the rate state starts on the first gyro reading
        self._started = True
        w = (self.rate + 0.5 * accel * dt) if self.rate_state else rates - self.bias
        if dt > 0.0:
            self._propagate(dt, w, accel)
        if self.rate_state:
            self._gyro_update(rates)
            w = self.rate
        p = self.param
        if q_triad is not None and self._sigma_att() > p.first_fix_above_rad:
            self.q = np.asarray(q_triad, float) / np.linalg.norm(q_triad)   # first fix: take it as it is
            self.P[:3, :3] = np.eye(3) * p.first_fix_sigma_rad ** 2
            self.P[:3, 3:] = self.P[3:, :3] = 0.0
        elif self.sun is not None:
            if np.linalg.norm(mag) > 0.0:
                self._mag_update(np.asarray(mag, float))
            if sun_mV is not None and self._sigma_att() <= p.first_fix_above_rad:
                read, injected = np.zeros(N_FACES, bool), np.zeros(N_FACES, bool)
                read[list(read_faces)] = True
                injected[list(injected_faces)] = True
                self._sun_update(np.asarray(sun_mV, float), read, injected & read, w)
                if self._sigma_att() < math.radians(5.0):      # the dark faces are known: learn their ambient
                    self.sun.learn_ambient(np.asarray(sun_mV, float), read, self.q)
        elif q_triad is not None:
            dq = compose(np.asarray(q_triad, float), np.array([*-self.q[:3], self.q[3]]))
            dq = dq if dq[3] >= 0.0 else -dq
            h = np.zeros((3, self.P.shape[0]))
            h[:, :3] = np.eye(3)
            self._update(2.0 * dq[:3], h, np.eye(3) * p.triad_sigma_rad ** 2)
        if not self.rate_state:
            self._smooth_rate(dt, rates - self.bias, accel)
        return self.q.copy(), self.rate.copy()


def make_estimator(name: str, q0: np.ndarray, sun_ref: np.ndarray, mag_ref: np.ndarray, lamp_distance_m: float,
                   face_offset_m: float, param: EstimatorParam = EstimatorParam()) -> GyroDrivenFilter:
    """A gyro-driven estimator by name (`dmr` or `mekf`); the thesis UKF is the FSW's own (`ukf`). The lamp sits at
    `lamp_distance_m` along the lab reference `sun_ref` (fswparam's sunvec_actual, the rig's lamp distance), the
    photodiodes `face_offset_m` from the centre (half the EM's side)."""
    if name not in ("dmr", "mekf"):
        raise ValueError(f"unknown estimator {name!r}: expected one of {', '.join(ESTIMATORS)}")
    sun = None
    if name == "dmr":
        s = np.asarray(sun_ref, float)
        sun = SunPhotodiodes(lamp_distance_m * s / np.linalg.norm(s), face_offset_m, param)
    return GyroDrivenFilter(name, q0, mag_ref, sun, param=param, rate_state=name == "dmr")
