"""The virtual engineering model: a Python port of the TSat ADCS flight software (thesis ch.3, Appendix A).

Pure algorithms named after the thesis's (gnc_process_ss ... gnc_thrust_alloc), the tsat_gnc cycle over an FswState,
and the FSW config (fswparam TOML, ground-command scripts).
"""

from bridge.lazy import exports

__getattr__, __all__ = exports(__name__, {
    ".attitude_kf": ("KfResult", "gnc_attitude_kf", "modified_chol", "propagate", "sigma_points", "ukf_weights"),
    ".control": ("ThrustAlloc", "TorqueCmd", "gnc_thrust_alloc", "gnc_torque_cmd"),
    ".fsw": ("tsat_gnc",),
    ".fswparam": ("DEFAULT_FSWPARAM", "FswConfigError", "FswParam", "load_fswparam"),
    ".guidance": ("CommandTable", "GroundCommand", "fsw_gnd_cmd", "load_command_script", "read_fswcmd"),
    ".quat": ("angle_between", "mult_quat", "properize", "quat_conj", "quat_z"),
    ".sensor_processing": ("gnc_process_gyro", "gnc_process_ss"),
    ".state": ("FswState",),
    ".triad": ("gnc_TRIAD",),
})
