"""The figures of merit shared by the procedures (judging a run as it happens) and the analysis (judging it
afterwards), so a verdict and its report can never disagree about what "converged" means."""

from __future__ import annotations

import numpy as np


def wrap180(deg: np.ndarray | float) -> np.ndarray | float:
    """An angle difference folded into [-180, 180)."""
    return (np.asarray(deg) + 180.0) % 360.0 - 180.0


def z_angle_deg(q: np.ndarray) -> np.ndarray:
    """The rotation about SBF-Z of scalar-last lab->SBF quaternions (N x 4), in (-180, 180]."""
    q = np.atleast_2d(q)
    return np.degrees(2.0 * np.arctan2(q[:, 2], q[:, 3]))


def attitude_error_deg(q_est: np.ndarray, q_true: np.ndarray) -> np.ndarray:
    """The minimum rotation angle between two attitudes (thesis Fig. 5-6), for N x 4 arrays; q and -q are equal."""
    q_est, q_true = np.atleast_2d(q_est), np.atleast_2d(q_true)
    n = np.linalg.norm(q_est, axis=1) * np.linalg.norm(q_true, axis=1)
    dot = np.abs(np.sum(q_est * q_true, axis=1)) / np.where(n > 0, n, 1.0)
    return np.degrees(2.0 * np.arccos(np.clip(dot, 0.0, 1.0)))


def converged_s(t: np.ndarray, err: np.ndarray, threshold: float, t0: float = 0.0) -> float | None:
    """Time after `t0` from which `|err|` stays below `threshold` to the end of the record (None if it never does
    or the record is empty)."""
    t, err = np.asarray(t, float), np.abs(np.asarray(err, float))
    if t.size == 0 or not np.isfinite(err[-1]) or err[-1] >= threshold:
        return None
    bad = np.nonzero(~(err < threshold))[0]
    start = t[bad[-1] + 1] if bad.size else t[0]
    return float(max(0.0, start - t0))


def rms(x: np.ndarray) -> float | None:
    x = np.asarray(x, float)
    return float(np.sqrt(np.mean(x * x))) if x.size else None
