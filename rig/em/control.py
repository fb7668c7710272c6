"""Attitude control law gnc_torque_cmd (A.5.5, eq. A.78) and thrust allocation gnc_thrust_alloc (A.6.5)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .fswparam import FswParam
from .quat import listing_norm, mult_quat, properize, quat_conj


@dataclass(frozen=True)
class TorqueCmd:
    torque_cmd: np.ndarray  # N m, SBF
    integ_term: np.ndarray  # running integral of 2 q_err dt
    q_err: np.ndarray  # properized error quaternion


def gnc_torque_cmd(att_quat: np.ndarray, body_rates: np.ndarray, att_quat_cmd: np.ndarray,
                   body_rates_cmd: np.ndarray, integ_term: np.ndarray, param: FswParam) -> TorqueCmd:
    """PID torque ``w x I w - 2 K_p q_err - K_i integ - K_d (w - w_cmd)``.

    As the C, not the pseudocode: ``q_err = conj(q_cmd) (x) q`` (A.77's ``conj(q) (x) q_cmd`` would be positive
    feedback with the minus sign), and the integral term is the running ``integ_term += 2 q_err dt`` instead of
    A.78's memoryless ``2 q_err dt``. As the listing, integ_term is clamped from above only (at integ_limit, the
    listing's 100); the ``integ_clamp_both_ways`` departure clamps it to +-integ_limit, the one-sided clamp being
    an evident slip that lets a negative error wind up unbounded.
    """
    w = np.asarray(body_rates, float)
    w_err = w - body_rates_cmd
    q_err = properize(mult_quat(quat_conj(att_quat_cmd), att_quat))
    gycouple = np.cross(w, param.inertia @ w)
    integ = np.minimum(integ_term + 2.0 * q_err[:3] * param.cyc_period, param.integ_limit)
    if param.fix("integ_clamp_both_ways"):
        integ = np.maximum(integ, -param.integ_limit)
    torque = gycouple - param.K_p * 2.0 * q_err[:3] - param.K_i * integ - param.K_d * w_err
    return TorqueCmd(torque, integ, q_err)


@dataclass(frozen=True)
class ThrustAlloc:
    thr_cmd: np.ndarray  # fraction 0..1 of full thrust per thruster
    torque_thr: np.ndarray  # predicted torque of those commands, N m (goes to M_tot for the UKF)
    fault: str | None  # "THRUSTER_99" (nothing within 90 deg), "ALLOCATION" (error above tolerance), None
    iterations: int
    in_deadband: bool


def gnc_thrust_alloc(torque_cmd: np.ndarray, param: FswParam, deadband: float | None = None) -> ThrustAlloc:
    """Iterative projection allocation (A.6.4): repeatedly give the thruster whose torque direction best matches
    the remaining error (largest strictly positive projection, ties to the lowest index) the projected amount.

    If the final error exceeds ``thr_alloc_tol``, all commands are 0 (the C's THRUST ALLOCATION FAULT). Commands
    above ``1 + eps`` are all scaled by the largest so the torque keeps its direction. ``deadband`` (6.1.5, default
    fswparam's): below it no thruster fires. The C's final torque sum runs one index past the thrusters (harmless
    there, entries beyond are zero); summed over the thrusters only here.
    """
    torque_cmd = np.asarray(torque_cmd, float)
    uvecs, mags = param.thr_torque_uvecs, param.thr_torque_mag
    band = param.thr_deadband if deadband is None else deadband
    zeros = np.zeros(len(mags))
    if _norm(torque_cmd) < band:
        return ThrustAlloc(zeros, np.zeros(3), None, 0, True)
    thr_trq = zeros.copy()
    actual = np.zeros(3)
    err = torque_cmd.copy()
    fault = None
    it = 0
    while _norm(err) > param.thr_alloc_tol and it < param.thr_alloc_maxiter:
        proj = uvecs[:, 0] * err[0] + uvecs[:, 1] * err[1] + uvecs[:, 2] * err[2]  # dot() per thruster, as the C
        sel = int(np.argmax(proj))
        if proj[sel] <= 0.0:
            fault = "THRUSTER_99"
            break
        thr_trq[sel] += proj[sel]
        actual = actual + proj[sel] * uvecs[sel]
        err = torque_cmd - actual
        it += 1
    if _norm(err) < param.thr_alloc_tol:
        thr_cmd = thr_trq / mags
        maxcmd = max(1.0, float(thr_cmd.max()))
        if maxcmd > 1.0 + param.eps:
            thr_cmd = thr_cmd / maxcmd
    else:
        thr_cmd = zeros
        fault = fault or "ALLOCATION"
    return ThrustAlloc(thr_cmd, thruster_torque(thr_cmd, param), fault, it, False)


def thruster_torque(thr_cmd: np.ndarray, param: FswParam) -> np.ndarray:
    """Predicted torque of the thruster commands, summed thruster by thruster as the listing (A.6.5 l.118-127).
    Ties between thrusters make the allocation sensitive to the last bit, so its sums keep the listing's order."""
    out = np.zeros(3)
    for q in range(len(thr_cmd)):
        out = out + thr_cmd[q] * param.thr_torque_mag[q] * param.thr_torque_uvecs[q]
    return out


def _norm(v: np.ndarray) -> float:
    return float(listing_norm(v))
