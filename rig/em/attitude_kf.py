"""The 7-state unscented Kalman filter gnc_attitude_kf (A.3.7 pseudocode, A.3.8 C listing).

State ``x = [q1 q2 q3 q4 wx wy wz]`` (lab-to-SBF quaternion, scalar last; SBF body rates, rad/s). Each cycle:
sigma points from a Cholesky factor of ``(n + lambda) Q``, RK4 propagation over one cycle with the total actuator
moment of the previous cycle, weighted mean and covariance plus W, and -- only when the cycle has a valid Sun
vector -- a linear update with the full measurement ``y = [q_meas, gyro rates]``. That last point is the thesis's
known weakness (5.2.3, 6.1.4): with sparse sun data the gyros are ignored and the filter drifts.

Choices where the listing is silent or typo'd:
- ``d()`` reads ``if (i = 4)`` in the extracted text: taken as ``==`` (otherwise every rate derivative is w_dot[0]).
- Kinematics ``q_dot = 0.5 Omega q`` as the code (the pseudocode A.50 omits the 0.5).
- ``inv_7x7`` (custom_math, not listed) is a plain inverse; ``L = Q_pre (Q_pre + R)^-1`` as the listing.

As the listing by default; each repair is a named departure (fswparam [departures], rig/em/README.md):
- ``testbed_mask_wdot`` (A.53, pseudocode only): the x/y components of w_dot are zeroed.
- Hemisphere: the listing "properizes" (q4 >= 0) every sigma point, the propagated points and, through TRIAD, the
  measurement. Near a 180 deg rotation (q4 ~ 0) that flips signs between points and wrecks the mean and
  covariance; the rig makes such attitudes routine. ``sigma_align_to_mean`` sign-aligns the points with the
  current mean instead (identical whenever q4 is not near 0), ``meas_align_to_estimate`` the measurement with the
  prediction, and ``flip_cross_covariance`` flips the quaternion/rate cross-covariance when the output quaternion
  is properized.
- ``symmetrise_covariance``: the Joseph-form result is symmetrised (the listing stores it as computed).
- ``repair_covariance``: a covariance that lost positive-definiteness (the listing's sqrt gives NaN, and NaN stays)
  is symmetrised and re-inflated with W; the caller counts it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .fswparam import FswParam
from .quat import listing_norm

N_STATE = 7


@dataclass(frozen=True)
class KfResult:
    x_hat: np.ndarray
    Q_kf: np.ndarray
    updated: bool  # measurement update done this cycle
    repaired: bool  # covariance had to be repaired before the sigma points


def ukf_lambda(n: int, alpha: float, k: float) -> float:
    """lambda = alpha^2 (n + k) - n (A.49)."""
    return alpha * alpha * (n + k) - n


def ukf_weights(n: int, alpha: float, beta: float, k: float) -> tuple[np.ndarray, np.ndarray]:
    """Unscented-transform weights (A.65-A.67); index 2n is the centre point, as sig_pts[.][14] in the C."""
    lam = ukf_lambda(n, alpha, k)
    ws = np.full(2 * n + 1, 1.0 / (2.0 * (n + lam)))
    wc = ws.copy()
    ws[2 * n] = lam / (n + lam)
    wc[2 * n] = lam / (n + lam) + (1.0 - alpha * alpha + beta)
    return ws, wc


def modified_chol(Q: np.ndarray, alpha: float, k: float) -> np.ndarray:
    """Lower Cholesky factor of Q scaled by sqrt(n + lambda) (A.45-A.49): ``x_til x_til^T = (n + lambda) Q``.

    The listing's column-by-column loops compute exactly the lower Cholesky factor; numpy's LAPACK call is used
    for it. Raises ``np.linalg.LinAlgError`` when Q is not positive definite.
    """
    n = Q.shape[0]
    return np.sqrt(n + ukf_lambda(n, alpha, k)) * np.linalg.cholesky(Q)


def modified_chol_listing(Q: np.ndarray, alpha: float, k: float) -> np.ndarray:
    """The listing's loops (A.3.8 l.376-424) literally: on a matrix that is not positive definite they take the
    square root of a negative pivot and the factor is NaN from that column on, as on the EM."""
    n = Q.shape[0]
    x = np.zeros((n, n))
    with np.errstate(all="ignore"):
        x[0, 0] = np.sqrt(Q[0, 0])
        for row in range(1, n):
            x[row, 0] = (1 / x[0, 0]) * Q[row, 0]
        for col in range(1, n):
            sum1 = 0.0
            for kk in range(col):
                sum1 = sum1 + x[col, kk] * x[col, kk]
            x[col, col] = np.sqrt(Q[col, col] - sum1)
            for row in range(col + 1, n):
                sum2 = 0.0
                for kk in range(col):
                    sum2 = sum2 + x[row, kk] * x[col, kk]
                x[row, col] = (1 / x[col, col]) * (Q[row, col] - sum2)
        return np.sqrt(n + ukf_lambda(n, alpha, k)) * x


def sigma_points(x_hat: np.ndarray, x_til: np.ndarray) -> np.ndarray:
    """2n+1 sigma points as columns: x + col_i, then x - col_i, then x itself (A.42-A.44, C ordering)."""
    return np.column_stack((x_hat[:, None] + x_til, x_hat[:, None] - x_til, x_hat))


def _normalise(X: np.ndarray, ref_q: np.ndarray | None) -> np.ndarray:
    """Unit quaternion rows 0..3 of each column; sign on ref_q's hemisphere, or properized (q4 >= 0, the listing)
    when ref_q is None (see module docstring)."""
    with np.errstate(all="ignore"):
        q = X[:4] / listing_norm(X[:4])
    q *= np.where((q[3] if ref_q is None else ref_q @ q) < 0.0, -1.0, 1.0)
    return np.vstack((q, X[4:]))


def d(X: np.ndarray, M_tot: np.ndarray, inertia: np.ndarray, inertia_inv: np.ndarray, testbed_mode: bool) -> np.ndarray:
    """State derivative of each column of X: 0.5 Omega(w) q (A.50, A.52 with the code's 0.5) and Euler's equation."""
    q1, q2, q3, q4 = X[0], X[1], X[2], X[3]
    w = X[4:7]
    wx, wy, wz = w
    qdot = 0.5 * np.array([q2 * wz - q3 * wy + q4 * wx,
                           -q1 * wz + q3 * wx + q4 * wy,
                           q1 * wy - q2 * wx + q4 * wz,
                           -q1 * wx - q2 * wy - q3 * wz])
    H = inertia @ w
    wdot = inertia_inv @ (M_tot[:, None] - np.cross(w.T, H.T).T)
    if testbed_mode:  # departure testbed_mask_wdot (A.53)
        wdot[:2] = 0.0
    return np.vstack((qdot, wdot))


def propagate(X: np.ndarray, dt: float, M_tot: np.ndarray, param: FswParam) -> np.ndarray:
    """One fourth-order Runge-Kutta step of every column (A.54-A.62), quaternions renormalised."""
    inertia_inv = np.linalg.inv(param.inertia)
    args = (M_tot, param.inertia, inertia_inv, param.fix("testbed_mask_wdot"))
    k1 = dt * d(X, *args)
    k2 = dt * d(X + 0.5 * k1, *args)
    k3 = dt * d(X + 0.5 * k2, *args)
    k4 = dt * d(X + k3, *args)
    X4 = X + (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0
    return _normalise(X4, X4[:4, -1] if param.fix("sigma_align_to_mean") else None)


def gnc_attitude_kf(x_hat: np.ndarray, Q_kf: np.ndarray, att_quat_meas: np.ndarray | None,
                    body_rates_meas: np.ndarray, M_tot: np.ndarray, param: FswParam) -> KfResult:
    """One filter cycle; ``att_quat_meas`` is None when the cycle has no valid Sun vector (no update, A.71)."""
    n = N_STATE
    repaired = False
    align = param.fix("sigma_align_to_mean")
    try:
        x_til = modified_chol(Q_kf, param.alpha_kf, param.k_kf)
    except np.linalg.LinAlgError:
        if param.fix("repair_covariance"):
            repaired = True
            Q_kf = 0.5 * (Q_kf + Q_kf.T) + param.W_kf
            w, v = np.linalg.eigh(Q_kf)
            Q_kf = (v * np.maximum(w, np.min(np.diag(param.W_kf)))) @ v.T
            x_til = modified_chol(Q_kf, param.alpha_kf, param.k_kf)
        else:
            x_til = modified_chol_listing(Q_kf, param.alpha_kf, param.k_kf)
    X = _normalise(sigma_points(x_hat, x_til), x_hat[:4] if align else None)
    X = propagate(X, param.cyc_period, np.asarray(M_tot, float), param)
    X = _normalise(X, X[:4, -1] if align else None)  # the listing normalises and properizes again (l.102-115)
    ws, wc = ukf_weights(n, param.alpha_kf, param.beta_kf, param.k_kf)
    x_pre = X @ ws
    dX = X - x_pre[:, None]
    Q_pre = (dX * wc) @ dX.T + param.W_kf
    if att_quat_meas is not None:
        q_meas = np.asarray(att_quat_meas, float)
        if param.fix("meas_align_to_estimate") and q_meas @ x_pre[:4] < 0.0:
            q_meas = -q_meas
        y = np.concatenate((q_meas, body_rates_meas))
        with np.errstate(all="ignore"):
            L = Q_pre @ np.linalg.inv(Q_pre + param.R_kf)  # A.70, l.170-182
            x_post = x_pre + L @ (y - x_pre)
            I_L = np.eye(n) - L
            Q_post = I_L @ Q_pre @ I_L.T + L @ param.R_kf @ L.T  # Joseph form (A.69)
    else:
        x_post, Q_post = x_pre, Q_pre
    x_post = x_post.copy()
    with np.errstate(all="ignore"):
        x_post[:4] /= listing_norm(x_post[:4])
    if x_post[3] < 0.0:
        x_post[:4] *= -1.0
        if param.fix("flip_cross_covariance"):
            flip = np.array([-1.0, -1.0, -1.0, -1.0, 1.0, 1.0, 1.0])
            Q_post = Q_post * np.outer(flip, flip)
    if param.fix("symmetrise_covariance"):
        Q_post = 0.5 * (Q_post + Q_post.T)
    return KfResult(x_post, Q_post, att_quat_meas is not None, repaired)
