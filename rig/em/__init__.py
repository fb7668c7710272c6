"""The virtual engineering model: a Python port of the TSat ADCS flight software (thesis ch.3, Appendix A).

Pure algorithms named after the thesis's (gnc_process_ss ... gnc_thrust_alloc), the tsat_gnc cycle over an FswState,
and the FSW config (fswparam TOML, ground-command scripts).
"""
from .attitude_kf import KfResult, gnc_attitude_kf, modified_chol, propagate, sigma_points, ukf_weights
from .control import ThrustAlloc, TorqueCmd, gnc_thrust_alloc, gnc_torque_cmd
from .fsw import tsat_gnc
from .fswparam import DEFAULT_FSWPARAM, FswConfigError, FswParam, load_fswparam
from .guidance import CommandTable, GroundCommand, fsw_gnd_cmd, load_command_script, read_fswcmd
from .quat import angle_between, mult_quat, properize, quat_conj, quat_z
from .sensor_processing import gnc_process_gyro, gnc_process_ss
from .state import FswState
from .triad import gnc_TRIAD

__all__ = [
    "CommandTable", "DEFAULT_FSWPARAM", "FswConfigError", "FswParam", "FswState", "GroundCommand", "KfResult",
    "ThrustAlloc", "TorqueCmd", "angle_between", "fsw_gnd_cmd", "gnc_TRIAD", "gnc_attitude_kf", "gnc_process_gyro",
    "gnc_process_ss", "gnc_thrust_alloc", "gnc_torque_cmd", "load_command_script", "load_fswparam", "modified_chol",
    "mult_quat", "propagate", "properize", "quat_conj", "quat_z", "read_fswcmd", "sigma_points", "tsat_gnc",
    "ukf_weights",
]
