"""Attitude measurement gnc_TRIAD (A.3.5) with the rig's reference vectors.

On the rig the "actual" vectors are lab-frame constants from fswparam instead of the IGRF model and the Sun
ephemeris of A.3.4 steps 1-30: the field is fed artificially along SBF +Z (5.2.1) and the lamp stands still.
"""
from __future__ import annotations

import numpy as np

from .quat import dcm_to_quat

_PARALLEL = 1e-6  # |B x s| below this: the two measured directions cannot fix an attitude


def _triad_frame(v1: np.ndarray, v2: np.ndarray) -> np.ndarray | None:
    """Columns r1 = v1, r2 = v1 x v2 / |v1 x v2|, r3 = r1 x r2 (A.31-A.36)."""
    r1 = v1 / np.linalg.norm(v1)
    r2 = np.cross(r1, v2)
    n2 = np.linalg.norm(r2)
    if n2 < _PARALLEL:
        return None
    r2 = r2 / n2
    return np.column_stack((r1, r2, np.cross(r1, r2)))


def gnc_TRIAD(B_magnetometer: np.ndarray, sunvec_meas: np.ndarray,
              B_actual: np.ndarray, sunvec_actual: np.ndarray) -> np.ndarray | None:
    """Measured lab-to-SBF quaternion from the measured field and Sun vector (SBF) and their lab references.

    ``A = [s1 s2 s3][r1 r2 r3]^T`` (A.37), converted as in Wertz p.415 (via ``dcm_to_quat``). Returns ``None``
    when either pair is parallel or the field is zero: the C would divide by zero and emit NaNs.
    """
    if np.linalg.norm(B_magnetometer) == 0.0:
        return None
    s = _triad_frame(np.asarray(B_magnetometer, float), np.asarray(sunvec_meas, float))
    r = _triad_frame(np.asarray(B_actual, float), np.asarray(sunvec_actual, float))
    if s is None or r is None:
        return None
    return dcm_to_quat(s @ r.T)
