"""Quaternion helpers of the thesis FSW (custom_math.c is not listed, so the convention is chosen here).

Layout is scalar last, ``q = [q1, q2, q3, q4]``, and ``q`` maps lab (the thesis's ECI) vectors to SBF.

``mult_quat`` is the Hamilton product on that layout. Chosen because with the C listing's error
``q_err = conj(q_cmd) (x) q`` it equals ``q (x)_Shuster conj(q_cmd)``: the rotation from the commanded to the
estimated attitude expressed in SBF, so ``-2 K_p q_err_vec`` in gnc_torque_cmd is a restoring torque in body axes,
and the thesis's 90 deg slew about +Z (Table 4.1) yields a torque about +Z (tested in test_em_control.py).
"""
from __future__ import annotations

import numpy as np


def listing_norm(v: np.ndarray) -> np.ndarray | float:
    """Euclidean norm of ``v`` (or of each column of a 2-D ``v``) as the listings compute it,
    ``sqrt(pow(v0,2) + pow(v1,2) + ...)`` in index order, so the port rounds as the C (which the compiler turns
    into ``v0*v0 + ...``; numpy's ``norm`` sums in another order and ``** 2`` may call pow)."""
    acc = v[0] * v[0]
    for i in range(1, len(v)):
        acc = acc + v[i] * v[i]
    return np.sqrt(acc)


def quat_conj(q: np.ndarray) -> np.ndarray:
    """Conjugate: the inverse rotation for a unit quaternion."""
    return np.array([-q[0], -q[1], -q[2], q[3]])


def mult_quat(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product ``p (x) q`` with scalar-last storage."""
    pv, ps = p[:3], p[3]
    qv, qs = q[:3], q[3]
    v = ps * qv + qs * pv + np.cross(pv, qv)
    return np.array([v[0], v[1], v[2], ps * qs - pv @ qv])


def properize(q: np.ndarray) -> np.ndarray:
    """Normalise and make the scalar part non-negative, as every thesis routine does after a quaternion update."""
    with np.errstate(invalid="ignore", divide="ignore"):  # a NaN or zero quaternion stays NaN, as in the listing
        q = q / listing_norm(q)
    return -q if q[3] < 0.0 else q


def quat_z(angle_rad: float) -> np.ndarray:
    """Lab-to-SBF quaternion of a body turned by ``angle_rad`` about +Z (the rig's only free axis)."""
    return np.array([0.0, 0.0, np.sin(angle_rad / 2.0), np.cos(angle_rad / 2.0)])


def quat_to_dcm(q: np.ndarray) -> np.ndarray:
    """Attitude matrix A (lab -> SBF) of a scalar-last quaternion, Shuster/Markley form."""
    e, s = q[:3], q[3]
    ex = np.array([[0.0, -e[2], e[1]], [e[2], 0.0, -e[0]], [-e[1], e[0], 0.0]])
    return (s * s - e @ e) * np.eye(3) + 2.0 * np.outer(e, e) - 2.0 * s * ex


def dcm_to_quat(a: np.ndarray) -> np.ndarray:
    """Quaternion of an attitude matrix by Shepperd's method, properized (departure ``triad_shepperd``).

    The thesis formula (``dcm_to_quat_wertz``) divides by ``4 q4``, which blows up near a 180 deg rotation (q4 -> 0);
    on the rig that is a real attitude (e.g. face 3 toward a lamp on lab +X). Shepperd uses the thesis formula when
    q4 is the largest component and the equivalent formula of the largest component otherwise.
    """
    tr = np.trace(a)
    cands = np.array([a[0, 0], a[1, 1], a[2, 2], tr])
    k = int(np.argmax(cands))
    if k == 3:
        s = 0.5 * np.sqrt(1.0 + tr)
        q = np.array([(a[1, 2] - a[2, 1]) / (4 * s), (a[2, 0] - a[0, 2]) / (4 * s), (a[0, 1] - a[1, 0]) / (4 * s), s])
    else:
        i, j, m = k, (k + 1) % 3, (k + 2) % 3
        qi = 0.5 * np.sqrt(1.0 + 2.0 * a[i, i] - tr)
        q = np.empty(4)
        q[i] = qi
        q[j] = (a[i, j] + a[j, i]) / (4 * qi)
        q[m] = (a[i, m] + a[m, i]) / (4 * qi)
        q[3] = (a[j, m] - a[m, j]) / (4 * qi)
    return properize(q)


def dcm_to_quat_wertz(a: np.ndarray) -> np.ndarray:
    """Quaternion of an attitude matrix as gnc_TRIAD's listing (A.3.5 l.277-296, Wertz p.415): q4 from the trace,
    the rest divided by 4 q4, then normalised and properized. NaN/inf near 180 deg, as the listing."""
    with np.errstate(all="ignore"):
        q4 = 0.5 * float(1.0 + a[0, 0] + a[1, 1] + a[2, 2]) ** 0.5 if 1.0 + a[0, 0] + a[1, 1] + a[2, 2] >= 0 \
            else float("nan")
        f = 1.0 / (4.0 * q4) if q4 != 0.0 else float("inf")
        q = np.array([f * (a[1, 2] - a[2, 1]), f * (a[2, 0] - a[0, 2]), f * (a[0, 1] - a[1, 0]), q4])
        q = q / listing_norm(q)
    return -q if q[3] < 0.0 else q


def angle_between(q1: np.ndarray, q2: np.ndarray) -> float:
    """Smallest rotation angle (rad) between two attitudes: the thesis's attitude-determination error (Fig. 5-6)."""
    c = abs(float(q1 @ q2)) / (np.linalg.norm(q1) * np.linalg.norm(q2))
    return float(2.0 * np.arccos(np.minimum(1.0, c)))  # NaN stays NaN (min(1.0, nan) would say 0 deg)
