"""Sensor processing task (A.2): gnc_process_ss and gnc_process_gyro, ported from the C listings."""
from __future__ import annotations

import numpy as np

from .fswparam import FswParam
from .quat import listing_norm


def gnc_process_ss(sunsensor_raw: np.ndarray, param: FswParam,
                   channels: tuple[int, ...] | frozenset[int] | None = None) -> tuple[bool, np.ndarray]:
    """Measured Sun unit vector in SBF from six sun-sensor voltages (mV), A.2.5.

    Returns ``(valid_sunvec_meas, sunvec_meas)``. Channels not in ``channels`` (default fswparam's
    ``ss_channels_used``) read zero (the EM, 5.1.3).
    Per axis the brighter of the two opposite faces wins (opposite faces cannot both see the Sun); a component whose
    magnitude is below ``ss_thresh`` is zeroed (the C uses fabs, the pseudocode A.2 does not: C kept). As in the C
    and not the pseudocode, a vector whose un-normalised norm is <= ``ss_min_vector_norm`` is declared invalid.
    """
    raw = np.zeros(6)
    used = sorted(param.ss_channels_used if channels is None else channels)
    raw[used] = np.asarray(sunsensor_raw, dtype=float)[used]
    ss_meas = raw / param.ss_full_scale_mV
    if not np.any(ss_meas > param.ss_thresh):
        return False, np.zeros(3)
    sunvec = np.empty(3)
    for axis in range(3):
        pos, neg = ss_meas[axis], ss_meas[axis + 3]
        sunvec[axis] = -neg if neg > pos else pos
        if abs(sunvec[axis]) < param.ss_thresh:
            sunvec[axis] = 0.0
    mag = float(listing_norm(sunvec))  # as the listing (l.82)
    if mag > param.ss_min_vector_norm:
        return True, sunvec / mag
    return False, np.zeros(3)


def gnc_process_gyro(gy_gyro_out: np.ndarray, param: FswParam) -> np.ndarray:
    """Measured SBF body rates (rad/s) from the six gyro registers, A.2.8.

    The C copies channels 0..2 straight through; which channel (and sign) serves each SBF axis is configuration here,
    since the EM has no gyros 0 and 1 and measures X and Y with gyros 3 and 4 on the opposite faces (5.1.2).
    """
    return param.gyro_axis_sign * np.asarray(gy_gyro_out, dtype=float)[list(param.gyro_axis_channel)]
