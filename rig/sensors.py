"""Sensor models after the thesis's datasheet figures (2.1) and TSATsim (4.2), each with its rate and latency.

* Six photodiode sun sensors, one per face: V = C cos(beta) (2.1), C scaled by the lamp's intensity and the inverse
  square of the distance from the face, field of view, ambient bias, noise, the EM's off-normal degradation and
  motion blindness (6.1.2), the edge-reflection loss (5.2.3), then clipping and ADC quantisation. Output in mV.
* Six 1-axis gyros, one per face, measuring the rate about the face's outward normal (5.1.3: "gyro 3 measures
  rotation about the negative SBF-X axis"): turn-on bias, bias random walk, white noise, saturation at the range,
  quantisation to the resolution. Output in rad/s (the FSW's unit, A.2.6).
* The magnetometer: the artificially fed field (5.1.3) in SBF, noise, saturation, resolution. Output in tesla.

All randomness comes from the numpy Generators handed in, so a run is a function of its seed.
"""
from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from rig.config import GyroConfig, MagnetometerConfig, RigConfig, SunSensorConfig
from rig.dynamics import Quat, Vec3, to_body
from bridge.em_model import FACE_NORMALS, N_FACES, EMConfig
from rig.faults import MAG_TARGET, FaultBook, Reading, gyro_target, sun_target
from rig.lamp import LampState

_DEG = math.pi / 180.0


def quantize(x: float, step: float) -> float:
    """Round to the nearest multiple of ``step`` (0: leave as is)."""
    return x if step <= 0.0 else round(x / step) * step


def saturate_quantize(x: float, step: float, limit: float) -> float:
    """Clip to +-limit, then round to a multiple of ``step`` that still lies within the limit."""
    if step <= 0.0:
        return min(limit, max(-limit, x))
    top = math.floor(limit / step)
    return min(top, max(-top, round(x / step))) * step


class SunSensors:
    """The six photodiodes, face-indexed (3.1.1)."""

    def __init__(self, cfg: SunSensorConfig, size_m: float, rng: np.random.Generator):
        self.cfg = cfg
        self._rng = rng
        self._half = 0.5 * size_m
        self._cos_fov = math.cos(cfg.fov_half_angle_deg * _DEG)
        # An n-bit ADC over full scale FS has steps FS / 2^n and tops out at code 2^n - 1.
        self._lsb = cfg.adc_full_scale_mV / 2 ** cfg.adc_bits if cfg.adc_bits > 0 else 0.0
        self._top = (2 ** cfg.adc_bits - 1) * self._lsb if cfg.adc_bits > 0 else cfg.adc_full_scale_mV
        self._start = cfg.offnormal_start_deg * _DEG
        self._span = max(90.0 * _DEG - self._start, 1e-9)
        r = 1.0 / math.sqrt(2.0)
        # The four edges around each face, as unit normals halfway between the face and its neighbour.
        self._edges = tuple(
            tuple(tuple(r * (a + b) for a, b in zip(FACE_NORMALS[f], FACE_NORMALS[g]))
                  for g in range(N_FACES) if g != f and g != (f + 3) % N_FACES)
            for f in range(N_FACES))

    def illumination_mV(self, q: Quat, w: Vec3, lamp: LampState) -> list[tuple[float, float]]:
        """Noise-free photodiode signal and off-normal angle (rad) per face, before bias and ADC."""
        if not lamp.on or lamp.intensity <= 0.0:
            return [(0.0, 0.5 * math.pi)] * N_FACES
        cfg = self.cfg
        p = to_body(q, lamp.position_m)
        pn = math.sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2])
        if not self._half < pn < math.inf:  # a lamp inside the EM lights nothing (and must not divide by zero)
            return [(0.0, 0.5 * math.pi)] * N_FACES
        u = (p[0] / pn, p[1] / pn, p[2] / pn)
        rate = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]) / (cfg.motion_blind_rate_deg_s * _DEG)
        gain = cfg.c_mV * lamp.intensity * math.exp(-rate * rate)
        width = cfg.reflection_width_deg * _DEG
        out = []
        for f, n in enumerate(FACE_NORMALS):
            d = (p[0] - self._half * n[0], p[1] - self._half * n[1], p[2] - self._half * n[2])
            r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
            cosb = (n[0] * d[0] + n[1] * d[1] + n[2] * d[2]) / math.sqrt(r2)
            if cosb <= self._cos_fov or cosb <= 0.0:
                out.append((0.0, 0.5 * math.pi))
                continue
            refl = 1.0
            if cfg.reflection_depth > 0.0:
                for e in self._edges[f]:
                    g = math.acos(max(-1.0, min(1.0, u[0] * e[0] + u[1] * e[1] + u[2] * e[2]))) / width
                    refl *= 1.0 - cfg.reflection_depth * math.exp(-0.5 * g * g)
            out.append((gain * (cfg.ref_distance_m ** 2 / r2) * cosb * refl, math.acos(min(1.0, cosb))))
        return out

    def measure(self, q: Quat, w: Vec3, lamp: LampState) -> list[float]:
        """Six ADC readings in mV."""
        cfg = self.cfg
        out = []
        noise = self._rng.standard_normal(N_FACES)
        for f, (signal, beta) in enumerate(self.illumination_mV(q, w, lamp)):
            sigma = cfg.noise_mV
            if signal > 0.0 and beta > self._start:
                extra = cfg.offnormal_noise_mV * (beta - self._start) / self._span
                sigma = math.sqrt(sigma * sigma + extra * extra)
            v = signal + cfg.ambient_bias_mV + sigma * float(noise[f])
            # Clip before quantising: the ADC cannot read beyond full scale, and round() of an overflowed float raises.
            v = 0.0 if math.isnan(v) else min(max(0.0, v), self._top)
            out.append(min(self._top, quantize(v, self._lsb)))
        return out


class Gyros:
    """Six ADIS16251 1-axis gyros, axis = the face's outward normal."""

    def __init__(self, cfg: GyroConfig, rng: np.random.Generator, range_deg_s: float = EMConfig().gyro_range_deg_s):
        self.cfg = cfg
        self._rng = rng
        self.bias_rad_s = [cfg.bias_sigma_deg_s * _DEG * float(b) for b in rng.standard_normal(N_FACES)]
        self._drift = cfg.bias_drift_deg_s_per_sqrt_s * _DEG * math.sqrt(1.0 / cfg.rate_hz)
        self._res = cfg.resolution_deg_s * _DEG
        self._range = range_deg_s * _DEG
        self._noise = cfg.noise_deg_s * _DEG
        self.limit_rad_s = saturate_quantize(self._range, self._res, self._range)   # the largest output

    def measure(self, w: Vec3) -> list[float]:
        """Six rate registers in rad/s; each call is one sample period, so the bias drifts by one period."""
        noise = self._rng.standard_normal(N_FACES)
        if self._drift > 0.0:
            for f, b in enumerate(self._rng.standard_normal(N_FACES)):
                self.bias_rad_s[f] += self._drift * float(b)
        out = []
        for f, n in enumerate(FACE_NORMALS):
            true = n[0] * w[0] + n[1] * w[1] + n[2] * w[2]
            out.append(saturate_quantize(true + self.bias_rad_s[f] + self._noise * float(noise[f]),
                                         self._res, self._range))
        return out


class Magnetometer:
    """The HMC5843 reading the field the rig feeds (5.1.3), in tesla along SBF axes."""

    def __init__(self, cfg: MagnetometerConfig, rng: np.random.Generator,
                 range_uT: float = EMConfig().mag_range_uT):
        self.cfg = cfg
        self._rng = rng
        self._field = tuple(b * 1e-6 for b in cfg.field_uT)
        self._res = cfg.resolution_uT * 1e-6
        self._range = range_uT * 1e-6
        self._noise = cfg.noise_uT * 1e-6

    def measure(self, q: Quat) -> Vec3:
        b = to_body(q, self._field) if self.cfg.field_frame == "lab" else self._field
        n = self._rng.standard_normal(3)
        return (saturate_quantize(b[0] + self._noise * float(n[0]), self._res, self._range),
                saturate_quantize(b[1] + self._noise * float(n[1]), self._res, self._range),
                saturate_quantize(b[2] + self._noise * float(n[2]), self._res, self._range))


@dataclass(frozen=True, slots=True)
class SensorReading:
    """One sensor value as it becomes available: ``t`` when it can be read, ``t_sample`` when it was measured."""

    kind: str            # "sun" (mV), "gyro" (rad/s) or "mag" (T, 3 components)
    face: int            # 0..5; -1 for the magnetometer
    t: float
    t_sample: float
    value: Reading
    saturated: bool = False   # a gyro at the end of its range
    clean: Reading | None = None   # the value before any fault (what the simulation stands in with)
    dead: bool = False             # a dead sensor: the physical channel gives nothing at all


class _Schedule:
    """Sample instants k / rate, robust to float accumulation."""

    def __init__(self, rate_hz: float):
        self.period = 1.0 / rate_hz
        self._k = 0

    def due(self, t: float) -> bool:
        if t + 1e-9 * self.period >= self._k * self.period:
            self._k = math.floor(t / self.period + 1e-9) + 1
            return True
        return False


class SensorSuite:
    """All simulated sensors, through the fault book and their latency, in release order."""

    def __init__(self, cfg: RigConfig, rngs: tuple[np.random.Generator, ...], faults: FaultBook):
        sun_rng, gyro_rng, mag_rng = rngs
        self.sun = SunSensors(cfg.sun_sensors, cfg.body.size_m, sun_rng)
        self.gyros = Gyros(cfg.gyros, gyro_rng, cfg.em.gyro_range_deg_s)
        self.mag = Magnetometer(cfg.magnetometer, mag_rng, cfg.em.mag_range_uT)
        self._faults = faults
        self._plan = ((_Schedule(cfg.sun_sensors.rate_hz), cfg.sun_sensors.latency_s),
                      (_Schedule(cfg.gyros.rate_hz), cfg.gyros.latency_s),
                      (_Schedule(cfg.magnetometer.rate_hz), cfg.magnetometer.latency_s))
        self._pending: list[tuple[float, int, SensorReading]] = []
        self._seq = 0

    def _queue(self, kind: str, face: int, target: str, t: float, latency: float, value: Reading,
               saturated: bool = False) -> None:
        faulty, delay = self._faults.sensor(target, t, value)
        release = t + latency + delay
        reading = SensorReading(kind, face, release, t, faulty, saturated, clean=value,
                                dead=self._faults.dead(target, t))
        heapq.heappush(self._pending, (release, self._seq, reading))
        self._seq += 1

    def sample(self, t: float, q: Quat, w: Vec3, lamp: LampState) -> list[SensorReading]:
        """Take the samples due at ``t`` and return every reading released by ``t``."""
        (sun_s, sun_lat), (gyro_s, gyro_lat), (mag_s, mag_lat) = self._plan
        if sun_s.due(t):
            for f, v in enumerate(self.sun.measure(q, w, lamp)):
                self._queue("sun", f, sun_target(f), t, sun_lat, v)
        if gyro_s.due(t):
            top = self.gyros.limit_rad_s
            for f, v in enumerate(self.gyros.measure(w)):
                self._queue("gyro", f, gyro_target(f), t, gyro_lat, v, abs(v) >= top)
        if mag_s.due(t):
            self._queue("mag", -1, MAG_TARGET, t, mag_lat, self.mag.measure(q))
        out = []
        horizon = t + 1e-9
        while self._pending and self._pending[0][0] <= horizon:
            out.append(heapq.heappop(self._pending)[2])
        return out
