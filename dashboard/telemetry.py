"""What the dashboard remembers of the bus: timestamped traces and the derived errors the operator watches.

Messages arrive on Zenoh's threads at up to a few hundred a second; the page is redrawn at its own rate. So each
handler only appends a row, and a plot asks for a window resampled onto a fixed grid of points (sample and hold),
which also puts series that arrive at different rates (truth 100 Hz, EM 2 Hz) on one x axis as uPlot requires.

Attitude-determination error is computed when an estimate arrives, against the truth at the estimate's testbed
time: the rotation angle of q_true^-1 q_est, signed by its Z component (on the 1-DOF rig this is simply estimated
minus true angle; on the 3-DOF sim it is the full error angle). Rate error likewise: |w_est - w_true|, signed by Z.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np

from bridge import messages as m
from bridge.attitude import attitude_error, wrap, yaw
from bridge.em_model import N_FACES

DEG = 180.0 / math.pi


class Trace:
    """Rows (t, values...) in arrival order, trimmed to the last `history_s` of testbed time."""

    def __init__(self, columns: int, history_s: float, capacity: int = 4096) -> None:
        self.columns = columns
        self.history_s = history_s
        self._t = np.empty(capacity)
        self._v = np.empty((capacity, columns))
        self._n = 0

    def __len__(self) -> int:
        return self._n

    def append(self, t: float, values: tuple[float, ...] | list[float]) -> None:
        if self._n and t < self._t[self._n - 1]:
            return  # out of order (a late sample from another node's clock): the plot is a function of time
        if self._n == len(self._t):
            self._compact(t)
        self._t[self._n] = t
        self._v[self._n] = values
        self._n += 1

    def _compact(self, t_now: float) -> None:
        """Drop rows older than the history; grow if the rest still fills the buffer."""
        keep = int(np.searchsorted(self._t[:self._n], t_now - self.history_s))
        rest = self._n - keep
        if rest > len(self._t) // 2:
            self._t = np.concatenate([self._t, np.empty(len(self._t))])
            self._v = np.concatenate([self._v, np.empty_like(self._v)])
        self._t[:rest] = self._t[keep:self._n]
        self._v[:rest] = self._v[keep:self._n]
        self._n = rest

    def first_t(self) -> float | None:
        return float(self._t[0]) if self._n else None

    def latest(self) -> tuple[float, np.ndarray] | None:
        return (float(self._t[self._n - 1]), self._v[self._n - 1].copy()) if self._n else None

    def at(self, grid: np.ndarray) -> np.ndarray | None:
        """Sample and hold onto `grid`: (len(grid), columns); before the first row, the first row. None if empty."""
        if not self._n:
            return None
        idx = np.searchsorted(self._t[:self._n], grid, side="right") - 1
        return self._v[np.clip(idx, 0, self._n - 1)]


class Unwrapper:
    """A continuous (multi-turn) angle from wrapped ones, starting in the turn of a reference angle."""

    def __init__(self) -> None:
        self.value: float | None = None

    def __call__(self, wrapped_deg: float, reference_deg: float) -> float:
        base = reference_deg if self.value is None else self.value
        self.value = base + wrap(wrapped_deg - base, 360.0)
        return self.value


@dataclass
class Scene:
    """The latest state the 3D view draws."""

    q_true: m.Quat | None = None
    truth_source: str = ""
    q_est: m.Quat | None = None
    sun_body: m.Vec3 | None = None      # the FSW's measured sun vector, SBF
    sun_valid: bool = False
    lamp: m.Lamp | None = None
    thrust: tuple[float, ...] = ()      # actual fraction of full thrust per thruster
    thrust_cmd: tuple[float, ...] = ()  # commanded fraction


class Telemetry:
    """Everything the plots and the scene need, fed by bus messages (thread-safe)."""

    def __init__(self, history_s: float) -> None:
        h = history_s
        self.lock = threading.Lock()
        self.truth = Trace(9, h, 1 << 14)                 # angle deg, rate deg/s, q (4), w rad/s (3)
        self.estimate = Trace(5, h)                       # angle, rate, AD error, rate error (deg, deg/s), trace P
        self.command = Trace(1, h)                        # commanded angle deg
        self.sun = [Trace(1, h) for _ in range(N_FACES)]   # mV
        self.gyro = [Trace(1, h) for _ in range(N_FACES)]  # deg/s
        self.thrusters: Trace | None = None               # commanded..., actual...
        self.n_thrusters = 0
        self.vision = Trace(2, h)                         # angle deg, quality
        self.pressure = Trace(1, h)                       # the selected chamber pressure, Pa (readings only)
        self.limit_pa: float | None = None                # the interlock's limit, from its verdicts
        self.vision_latest: m.VisionAngle | None = None
        self.scene = Scene()
        self.t_latest = -math.inf
        self._est_unwrap = Unwrapper()
        self._cmd_unwrap = Unwrapper()

    def _seen(self, t: float) -> None:
        if t > self.t_latest:
            self.t_latest = t

    # --- handlers (bridge Node callbacks: (msg, key)) ----------------------------------------------------------

    def on_truth(self, msg: m.TruthAttitude, _key: str = "") -> None:
        with self.lock:
            self._seen(msg.t)
            self.truth.append(msg.t, (msg.angle_deg, msg.rate_deg_s, *msg.q, *msg.w))
            self.scene.q_true, self.scene.truth_source = msg.q, msg.source

    def on_em_attitude(self, msg: m.EmAttitude, _key: str = "") -> None:
        with self.lock:
            self._seen(msg.t)
            rows = self.truth.at(np.array([msg.t]))   # the truth at the estimate's time (sample and hold)
            truth = rows[0] if rows is not None else None
            angle = self._est_unwrap(yaw(msg.q_est) * DEG, float(truth[0]) if truth is not None else 0.0)
            rate = msg.w_est[2] * DEG
            ad_err = rate_err = 0.0
            if truth is not None:
                q_true, w_true = tuple(truth[2:6]), truth[6:9]
                ad_err = attitude_error(msg.q_est, q_true) * DEG
                dw = [a - b for a, b in zip(msg.w_est, w_true)]
                rate_err = math.copysign(math.sqrt(sum(d * d for d in dw)), dw[2]) * DEG
            self.estimate.append(msg.t, (angle, rate, ad_err, rate_err, msg.cov_trace))
            self.scene.q_est = msg.q_est

    def on_em_control(self, msg: m.EmControl, _key: str = "") -> None:
        with self.lock:
            self._seen(msg.t)
            ref = self.estimate.latest()
            self.command.append(msg.t, (self._cmd_unwrap(yaw(msg.q_cmd) * DEG, float(ref[1][0]) if ref else 0.0),))

    def on_em_sensors(self, msg: m.EmSensors, _key: str = "") -> None:
        with self.lock:
            self._seen(msg.t)
            self.scene.sun_body, self.scene.sun_valid = msg.sun_vec, msg.sun_valid

    def on_sun(self, msg: m.SunSensor, _key: str = "") -> None:
        if 0 <= msg.face < N_FACES:
            with self.lock:
                self._seen(msg.t)
                self.sun[msg.face].append(msg.t, (msg.voltage_mv,))

    def on_gyro(self, msg: m.Gyro, _key: str = "") -> None:
        if 0 <= msg.face < N_FACES:
            with self.lock:
                self._seen(msg.t)
                self.gyro[msg.face].append(msg.t, (msg.rate_rad_s * DEG,))

    def on_thrusters(self, msg: m.ThrusterState, _key: str = "") -> None:
        n = len(msg.commanded)
        if n == 0 or len(msg.actual) != n:
            return
        with self.lock:
            self._seen(msg.t)
            if self.thrusters is None or n != self.n_thrusters:  # a different rig configuration: start afresh
                self.thrusters, self.n_thrusters = Trace(2 * n, self.truth.history_s), n
            self.thrusters.append(msg.t, [*msg.commanded, *msg.actual])
            self.scene.thrust, self.scene.thrust_cmd = tuple(msg.actual), tuple(msg.commanded)

    def on_lamp(self, msg: m.Lamp, _key: str = "") -> None:
        with self.lock:
            self._seen(msg.t)
            self.scene.lamp = msg

    def on_pressure(self, msg: m.ChamberPressure, _key: str = "") -> None:
        if msg.pressure_pa is not None and msg.pressure_pa > 0.0:  # a log plot: no reading is a gap held over
            with self.lock:
                self._seen(msg.t)
                self.pressure.append(msg.t, (msg.pressure_pa,))

    def on_interlock(self, msg: m.Interlock, _key: str = "") -> None:
        with self.lock:
            self.limit_pa = msg.limit_pa

    def on_vision(self, msg: m.VisionAngle, _key: str = "") -> None:
        with self.lock:
            self._seen(msg.t)
            self.vision_latest = msg
            if msg.angle_deg is not None:
                self.vision.append(msg.t, (msg.angle_deg, msg.quality))

    # --- views --------------------------------------------------------------------------------------------------

    def grid(self, span_s: float, points: int, since: float | None = None) -> np.ndarray | None:
        """`points` testbed times ending at the latest message, `span_s` long but not before `since` (the first
        sample of what is plotted); None before any message."""
        if not math.isfinite(self.t_latest):
            return None
        start = self.t_latest - span_s if since is None else max(self.t_latest - span_s, since)
        return np.linspace(start, self.t_latest, points)
