"""The virtual engineering model: a Python port of the TSat ADCS flight software (thesis ch.3, Appendix A), the
listing by default (fswparam [departures] for its repairs), and the listings in C behind it (rig.em.flight_c).

Pure algorithms named after the thesis's (gnc_process_ss ... gnc_thrust_alloc), the tsat_gnc cycle over an FswState,
and the FSW config (fswparam TOML, ground-command scripts).
"""
from bridge.lazy import lazy_exports

# Imported on first use: `hil em` goes on the bus (its first heartbeat) before the flight software's numpy loads.
__getattr__, __dir__ = lazy_exports(__name__, {
    "rig.em.attitude_kf": ("KfResult", "gnc_attitude_kf", "modified_chol", "propagate", "sigma_points",
                           "ukf_weights"),
    "rig.em.cli": ("fsw_metadata",),
    "rig.em.computer": ("EmComputer",),
    "rig.em.control": ("ThrustAlloc", "TorqueCmd", "gnc_thrust_alloc", "gnc_torque_cmd"),
    "rig.em.estimator_names": ("ESTIMATORS",),
    "rig.em.estimator_task": ("EstimatorTask",),
    "rig.em.fsw": ("gnc_attitude_determination", "gnc_sensor_processing", "tsat_gnc"),
    "rig.em.fswparam": ("DEFAULT_FSWPARAM", "DEPARTURES", "FswConfigError", "FswParam", "load_fswparam"),
    "rig.em.guidance": ("CommandTable", "GroundCommand", "fsw_gnd_cmd", "load_command_script", "read_fswcmd"),
    "rig.em.quat": ("angle_between", "mult_quat", "properize", "quat_conj", "quat_z"),
    "rig.em.sensor_processing": ("gnc_process_gyro", "gnc_process_ss"),
    "rig.em.state": ("FswState",),
    "rig.em.triad": ("gnc_TRIAD",),
})
