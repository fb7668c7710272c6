"""The FSW master tsat_gnc (A.1.2): the five tasks of one control cycle over the shared state."""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .attitude_kf import gnc_attitude_kf
from .control import gnc_thrust_alloc, gnc_torque_cmd, thruster_torque
from .fswparam import FswParam
from .guidance import CommandTable, GroundCommand, gnc_guidance
from .sensor_processing import gnc_process_gyro, gnc_process_ss
from .state import FswState
from .triad import gnc_TRIAD

_IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])
_Z_ONLY = np.array([0.0, 0.0, 1.0])


def gnc_sensor_processing(fsw: FswState, param: FswParam) -> None:
    fsw.valid_sunvec_meas, fsw.sunvec_meas = gnc_process_ss(fsw.sunsensor_raw, param, fsw.ss_channels)
    fsw.body_rates_meas = gnc_process_gyro(fsw.gy_gyro_out, param)


def gnc_attitude_determination(fsw: FswState, param: FswParam) -> None:
    """TRIAD when the Sun is seen, then the UKF (A.3.2). A degenerate TRIAD (field parallel to the Sun) is NaN as
    in the listing, or no measurement with the ``triad_degenerate_no_meas`` departure."""
    q_meas = None
    if fsw.valid_sunvec_meas:
        q_meas = gnc_TRIAD(fsw.B_magnetometer, fsw.sunvec_meas, param.B_actual, param.sunvec_actual,
                           param.fix("triad_shepperd"), param.fix("triad_degenerate_no_meas"))
        if q_meas is None:
            fsw.count("triad_degenerate")
    fsw.att_quat_meas = _IDENTITY.copy() if q_meas is None else q_meas
    if not fsw.use_attitude_kf:
        fsw.att_quat, fsw.body_rates = fsw.att_quat_meas.copy(), fsw.body_rates_meas.copy()
        return
    res = gnc_attitude_kf(np.concatenate((fsw.att_quat, fsw.body_rates)), fsw.Q_kf, q_meas,
                          fsw.body_rates_meas, fsw.M_tot, param)
    if res.repaired:
        fsw.count("kf_covariance_repaired")
    fsw.att_quat, fsw.body_rates, fsw.Q_kf = res.x_hat[:4], res.x_hat[4:], res.Q_kf


def gnc_attitude_cl(fsw: FswState, param: FswParam) -> None:
    """Control law wrapper (A.5.2: the C runs gnc_torque_cmd every cycle; the pseudocode's "only with a valid Sun
    vector" is commented out there, C kept). With the ``testbed_mask_torque`` departure only the Z torque is kept."""
    res = gnc_torque_cmd(fsw.att_quat, fsw.body_rates, fsw.att_quat_cmd, fsw.body_rates_cmd, fsw.integ_term, param)
    fsw.integ_term = res.integ_term
    fsw.torque_cmd = res.torque_cmd * _Z_ONLY if param.fix("testbed_mask_torque") else res.torque_cmd


def gnc_cmd_prep(fsw: FswState, param: FswParam) -> None:
    """Thrust allocation, then M_tot = thruster torque (A.6.2). With the control law off the thrusters keep their
    ground-commanded levels and M_tot is their torque."""
    fsw.thr_fault = False
    if fsw.control_enabled:
        alloc = gnc_thrust_alloc(fsw.torque_cmd, param)
        fsw.thr_cmd, fsw.thr_fault = alloc.thr_cmd, alloc.fault is not None
        if alloc.fault:
            fsw.count(f"thrust_alloc_{alloc.fault.lower()}")
    fsw.torque_thr = thruster_torque(fsw.thr_cmd, param)
    fsw.M_tot = fsw.torque_thr.copy()


def tsat_gnc(fsw: FswState, param: FswParam, table: CommandTable,
             determine: Callable[[FswState, FswParam], None] = gnc_attitude_determination) -> list[GroundCommand]:
    """One control cycle: sensor processing, attitude determination, guidance, control law, command preparation,
    then the FSW clock advances by one period. The caller has written the sensor inputs into ``fsw``.
    ``determine`` is the attitude-determination task: the thesis's TRIAD + UKF, or another estimator
    (rig/em/estimator_task.py, ``hil em --estimator``). Returns the ground commands executed this cycle."""
    gnc_sensor_processing(fsw, param)
    determine(fsw, param)
    executed = gnc_guidance(fsw, table, param)
    if fsw.control_enabled:
        gnc_attitude_cl(fsw, param)
    else:
        fsw.torque_cmd = np.zeros(3)
    gnc_cmd_prep(fsw, param)
    fsw.time_cntr += 1
    fsw.time = fsw.time_cntr * param.cyc_period
    return executed
