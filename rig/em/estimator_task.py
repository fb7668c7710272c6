"""Another estimator in the FSW's attitude-determination task: `hil em --estimator NAME`, and `hil resim`.

The task takes the place of gnc_attitude_determination (A.3.2) in tsat_gnc, between sensor processing and
guidance, so the control law flies on its estimate; every other task, the telemetry and the link are the FSW's.
It runs on what the FSW has read and processed this cycle (fsw.sunsensor_raw, body_rates_meas, B_magnetometer,
the M_tot of the last cycle) and fills the same fields the UKF fills: the TRIAD measurement (repaired: Shepperd's
conversion and no measurement when degenerate, since the listing's NaN at 180 deg would only be the first fix's),
the estimate, and Q_kf from the filter's covariance (quaternion part P_theta / 4, rates: the rate covariance), so
the telemetry's Q_kf_trace means what it means for the UKF. With use_attitude_kf off (ground command ESTIMATOR 0)
the FSW's own TRIAD pass-through runs, as in the listing.
"""

from __future__ import annotations

import numpy as np

from bridge.em_model import EMConfig

from .estimators import EstimatorParam, make_estimator
from .fsw import gnc_attitude_determination
from .fswparam import FswParam
from .state import FswState
from .triad import gnc_TRIAD

_IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


class EstimatorTask:
    """gnc_attitude_determination with a gyro-driven estimator (`dmr` or `mekf`, rig/em/estimators.py)."""

    def __init__(self, name: str, param: FswParam, em: EMConfig, lamp_distance_m: float, face_offset_m: float,
                 est_param: EstimatorParam = EstimatorParam()):
        self.name = name
        self.filter = make_estimator(name, param.att_quat0, param.sunvec_actual, param.B_actual, lamp_distance_m,
                                     face_offset_m, est_param)
        self._fitted = frozenset(em.fitted_faces)
        self._missing = frozenset(em.missing_faces)
        self._inv_inertia = np.linalg.inv(param.inertia)
        self._last_time: float | None = None

    def __call__(self, fsw: FswState, param: FswParam) -> None:
        if not fsw.use_attitude_kf:
            gnc_attitude_determination(fsw, param)
            return
        q_meas = gnc_TRIAD(fsw.B_magnetometer, fsw.sunvec_meas, param.B_actual, param.sunvec_actual,
                           shepperd=True, degenerate_no_meas=True) if fsw.valid_sunvec_meas else None
        fsw.att_quat_meas = _IDENTITY.copy() if q_meas is None else q_meas
        dt = 0.0 if self._last_time is None else fsw.time - self._last_time
        self._last_time = fsw.time
        # The faces whose register holds a reading: the EM's own, and the missing ones the testbed injects.
        injected = frozenset(fsw.ss_channels) & self._missing
        q, w = self.filter.cycle(dt, fsw.body_rates_meas, fsw.B_magnetometer, q_meas, sun_mV=fsw.sunsensor_raw,
                                 read_faces=self._fitted | injected, injected_faces=injected,
                                 accel=self._inv_inertia @ fsw.M_tot)
        fsw.att_quat, fsw.body_rates = q, w
        cov = np.zeros((7, 7))
        cov[:3, :3] = 0.25 * self.filter.P[:3, :3]
        cov[4:, 4:] = self.filter.rate_covariance()
        fsw.Q_kf = cov
