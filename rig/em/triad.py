"""Attitude measurement gnc_TRIAD (A.3.5) with the rig's reference vectors.

On the rig the "actual" vectors are lab-frame constants from fswparam instead of the IGRF model and the Sun
ephemeris of A.3.4 steps 1-30: the field is fed artificially along SBF +Z (5.2.1) and the lamp stands still.
"""
from __future__ import annotations

import numpy as np

from .quat import dcm_to_quat, dcm_to_quat_wertz, listing_norm

_PARALLEL = 1e-6  # |B x s| below this: the two measured directions cannot fix an attitude (departure only)
_NAN_QUAT = np.full(4, np.nan)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / listing_norm(v)


def _triad_frame(r1: np.ndarray, v2: np.ndarray) -> np.ndarray:
    """Columns r1, r2 = r1 x v2 / |r1 x v2|, r3 = r1 x r2 (A.31-A.36, listing l.217-253)."""
    r2 = _unit(np.cross(r1, v2))
    return np.column_stack((r1, r2, np.cross(r1, r2)))


def gnc_TRIAD(B_magnetometer: np.ndarray, sunvec_meas: np.ndarray, B_actual: np.ndarray,
              sunvec_actual: np.ndarray, shepperd: bool = False, degenerate_no_meas: bool = False) -> np.ndarray | None:
    """Measured lab-to-SBF quaternion from the measured field and Sun vector (SBF) and their lab references.

    ``A = [s1 s2 s3][r1 r2 r3]^T`` (A.37), converted as in Wertz p.415 (``dcm_to_quat_wertz``) or, with the
    ``triad_shepperd`` departure, by Shepperd's method. As the listing, the measured field is normalised, the
    references are taken as unit vectors, and parallel vectors or a zero field give NaN; with the
    ``triad_degenerate_no_meas`` departure they give ``None`` (no measurement) instead.
    """
    B = np.asarray(B_magnetometer, float)
    if degenerate_no_meas:
        if np.linalg.norm(B) == 0.0 or min(np.linalg.norm(np.cross(B / np.linalg.norm(B), sunvec_meas)),
                                           np.linalg.norm(np.cross(B_actual, sunvec_actual))) < _PARALLEL:
            return None
    with np.errstate(all="ignore"):
        s = _triad_frame(_unit(B), np.asarray(sunvec_meas, float))
        r = _triad_frame(np.asarray(B_actual, float), np.asarray(sunvec_actual, float))
        a = np.outer(s[:, 0], r[:, 0]) + np.outer(s[:, 1], r[:, 1]) + np.outer(s[:, 2], r[:, 2])  # mult_3x3
    if not np.all(np.isfinite(a)):
        return _NAN_QUAT.copy()
    return dcm_to_quat(a) if shepperd else dcm_to_quat_wertz(a)
