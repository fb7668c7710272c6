"""The FSW state variable structure (the thesis's ``fswstate`` struct, A.8), limited to what the rig FSW uses."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .fswparam import FswParam


def _zeros(n: int) -> np.ndarray:
    return np.zeros(n)


@dataclass
class FswState:
    """Shared FSW variables, written by one task and read by the next, constant between cycles (3.1.2)."""
    time_cntr: int = 0
    time: float = 0.0  # FSW mission time, s: time_cntr * cyc_period (A.1.2)
    # sensor inputs, written by the hardware layer before each cycle
    sunsensor_raw: np.ndarray = field(default_factory=lambda: _zeros(6))  # mV per channel
    gy_gyro_out: np.ndarray = field(default_factory=lambda: _zeros(6))  # rad/s per channel
    B_magnetometer: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    # sensor processing
    valid_sunvec_meas: bool = False
    sunvec_meas: np.ndarray = field(default_factory=lambda: _zeros(3))
    body_rates_meas: np.ndarray = field(default_factory=lambda: _zeros(3))
    # attitude determination
    att_quat_meas: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))
    att_quat: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))
    body_rates: np.ndarray = field(default_factory=lambda: _zeros(3))
    Q_kf: np.ndarray = field(default_factory=lambda: np.eye(7))
    # guidance
    att_quat_cmd: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))
    body_rates_cmd: np.ndarray = field(default_factory=lambda: _zeros(3))
    control_enabled: bool = True
    use_attitude_kf: bool = True
    ss_channels: frozenset[int] = frozenset(range(6))  # sun-sensor channels read this cycle
    # control law and command preparation
    integ_term: np.ndarray = field(default_factory=lambda: _zeros(3))
    torque_cmd: np.ndarray = field(default_factory=lambda: _zeros(3))
    thr_cmd: np.ndarray = field(default_factory=lambda: _zeros(2))
    torque_thr: np.ndarray = field(default_factory=lambda: _zeros(3))
    M_tot: np.ndarray = field(default_factory=lambda: _zeros(3))
    thr_fault: bool = False
    # counters of events the thesis only printf's (THRUSTER 99, allocation fault, KF covariance repair)
    events: dict[str, int] = field(default_factory=dict)

    @classmethod
    def initial(cls, param: FswParam) -> "FswState":
        """State after initialize_fsw: estimate, covariance and commands from fswparam."""
        return cls(att_quat=param.att_quat0.copy(), body_rates=param.body_rates0.copy(), Q_kf=param.Q0_kf.copy(),
                   att_quat_cmd=param.att_quat_cmd0.copy(), body_rates_cmd=param.body_rates_cmd0.copy(),
                   control_enabled=param.control_enabled, use_attitude_kf=param.use_attitude_kf,
                   ss_channels=frozenset(param.ss_channels_used),
                   thr_cmd=np.zeros(param.num_thr))

    def count(self, name: str) -> None:
        self.events[name] = self.events.get(name, 0) + 1
