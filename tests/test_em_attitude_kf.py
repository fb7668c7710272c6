"""gnc_attitude_kf pieces against A.3.7: lambda, weights, Cholesky, sigma points, dynamics, update."""
import numpy as np
import pytest
from filterpy.kalman import MerweScaledSigmaPoints

from rig.em import gnc_attitude_kf, load_fswparam, modified_chol, propagate, quat_z, sigma_points, ukf_weights
from rig.em.attitude_kf import d, ukf_lambda
from rig.em.quat import properize, angle_between

N = 7


def chol_as_listed(Q, alpha, k):
    """The thesis's modified_chol loops (A.45-A.49), transcribed literally."""
    n = Q.shape[0]
    x = np.zeros((n, n))
    x[0, 0] = np.sqrt(Q[0, 0])
    for row in range(1, n):
        x[row, 0] = Q[row, 0] / x[0, 0]
    for col in range(1, n):
        x[col, col] = np.sqrt(Q[col, col] - sum(x[col, kk] ** 2 for kk in range(col)))
        for row in range(col + 1, n):
            x[row, col] = (Q[row, col] - sum(x[row, kk] * x[col, kk] for kk in range(col))) / x[col, col]
    lam = alpha * alpha * (n + k) - n
    return np.sqrt(n + lam) * x


def spd(seed):
    a = np.random.default_rng(seed).normal(size=(N, N))
    return a @ a.T + N * np.eye(N)


@pytest.mark.parametrize("alpha,beta,k", [(1.0, 2.0, 0.0), (1e-3, 2.0, 0.0), (0.5, 2.0, 3.0 - N)])
def test_weights_match_a65_a67_and_filterpy(alpha, beta, k):
    ws, wc = ukf_weights(N, alpha, beta, k)
    lam = alpha ** 2 * (N + k) - N
    assert np.isclose(ukf_lambda(N, alpha, k), lam)
    assert np.isclose(ws[-1], lam / (N + lam))
    assert np.isclose(wc[-1], lam / (N + lam) + 1 - alpha ** 2 + beta)
    assert np.allclose(ws[:-1], 1 / (2 * (N + lam)))
    assert np.isclose(ws.sum(), 1.0)
    ref = MerweScaledSigmaPoints(N, alpha=alpha, beta=beta, kappa=k)  # centre first there
    assert np.allclose(np.roll(ws, 1), ref.Wm) and np.allclose(np.roll(wc, 1), ref.Wc)


@pytest.mark.parametrize("alpha,k", [(1.0, 0.0), (0.3, 1.0)])
def test_modified_chol_equals_the_listed_loops(alpha, k):
    Q = spd(1)
    x_til = modified_chol(Q, alpha, k)
    assert np.allclose(x_til, chol_as_listed(Q, alpha, k))
    assert np.allclose(x_til @ x_til.T, (N + ukf_lambda(N, alpha, k)) * Q)


def test_sigma_points_match_filterpy_set():
    Q = spd(2)
    x = np.arange(N, dtype=float)
    alpha, k = 0.7, 0.0
    X = sigma_points(x, modified_chol(Q, alpha, k))
    assert X.shape == (N, 2 * N + 1) and np.allclose(X[:, -1], x)
    ref = MerweScaledSigmaPoints(N, alpha=alpha, beta=2.0, kappa=k).sigma_points(x, Q)  # rows, centre first
    assert np.allclose(np.sort(X.T, axis=0), np.sort(ref, axis=0))
    # the points reproduce the mean and covariance they came from
    ws, wc = ukf_weights(N, alpha, 2.0, k)
    dX = X - x[:, None]
    assert np.allclose(X @ ws, x)
    assert np.allclose((dX * ws) @ dX.T, Q)


def test_dynamics_kinematics_and_testbed_mode():
    p = load_fswparam()
    inertia = p.inertia
    X = np.array([[0, 0, 0, 1, 0, 0, 0.1]], float).T
    tau = np.array([1e-6, 2e-6, 3e-6])
    dx = d(X, tau, inertia, np.linalg.inv(inertia), testbed_mode=True)[:, 0]
    assert np.isclose(dx[2], 0.05)  # q3' = 0.5 wz q4 (C's 0.5)
    assert dx[4] == 0 and dx[5] == 0 and np.isclose(dx[6], 3e-6 / inertia[2, 2])  # A.53
    dx = d(X, tau, inertia, np.linalg.inv(inertia), testbed_mode=False)[:, 0]
    assert np.allclose(dx[4:], tau / np.diag(inertia))


def test_rk4_propagates_a_constant_spin():
    p = load_fswparam()
    w = 0.2
    X = np.concatenate((quat_z(0.3), [0, 0, w]))[:, None]
    X1 = propagate(X, p.cyc_period, np.zeros(3), p)
    assert angle_between(X1[:4, 0], quat_z(0.3 + w * p.cyc_period)) < 1e-8
    assert np.isclose(np.linalg.norm(X1[:4, 0]), 1.0)


def test_no_measurement_only_propagates_and_grows_covariance():
    p = load_fswparam()
    x = np.concatenate((quat_z(0.5), [0, 0, 0.01]))
    Q = np.diag([1e-4] * 4 + [1e-6] * 3)
    res = gnc_attitude_kf(x, Q, None, np.zeros(3), np.zeros(3), p)
    assert not res.updated
    assert angle_between(res.x_hat[:4], quat_z(0.5 + 0.01 * p.cyc_period)) < 1e-6
    # the spin-angle variance (along the tangent of the Z rotation) grows, the rate variance by W
    q = res.x_hat[:4]
    t = np.array([0.0, 0.0, q[3], -q[2]])
    assert t @ res.Q_kf[:4, :4] @ t > t @ Q[:4, :4] @ t
    assert np.isclose(res.Q_kf[6, 6], Q[6, 6] + p.W_kf[6, 6])


def test_update_pulls_toward_measurement_and_shrinks_covariance():
    p = load_fswparam()
    x = np.concatenate((quat_z(0.0), [0, 0, 0]))
    res = gnc_attitude_kf(x, p.Q0_kf, quat_z(np.radians(40)), np.array([0, 0, 0.001]), np.zeros(3), p)
    assert res.updated
    # Q0 >> R: the estimate jumps almost onto the measurement (L ~ I)
    assert angle_between(res.x_hat[:4], quat_z(np.radians(40))) < np.radians(0.5)
    assert np.trace(res.Q_kf) < 0.1 * np.trace(p.Q0_kf)


def _near_180(p):
    # truth at 179 deg, measurements properized onto the other hemisphere (q4 >= 0 from TRIAD)
    q = quat_z(np.radians(179.0))
    x = np.concatenate((q, [0, 0, 0]))
    Q = np.diag([1e-4] * 4 + [1e-6] * 3)
    worst = 0.0
    for meas_deg in (181.0, 179.5, -179.0):
        res = gnc_attitude_kf(x, Q, properize(quat_z(np.radians(meas_deg))), np.zeros(3), np.zeros(3), p)
        worst = max(worst, np.degrees(angle_between(res.x_hat[:4], q)))
        x, Q = res.x_hat, res.Q_kf
        assert res.x_hat[3] >= 0
    return worst


def test_measurement_across_the_double_cover_near_180_deg():
    """The listing's sign handling mixes the hemispheres near 180 deg; the three hemisphere departures fix it."""
    p = load_fswparam()
    assert _near_180(p) > 3.0
    fixed = p.with_fixes("sigma_align_to_mean", "meas_align_to_estimate", "flip_cross_covariance")
    assert _near_180(fixed) < 1.0


def test_broken_covariance_is_nan_as_the_listing_or_repaired():
    p = load_fswparam()
    x = np.concatenate((quat_z(0.0), [0, 0, 0]))
    Q = -np.eye(7)
    res = gnc_attitude_kf(x, Q, None, np.zeros(3), np.zeros(3), p)
    assert not res.repaired and np.all(np.isnan(res.x_hat))  # sqrt of a negative pivot, as on the EM
    res = gnc_attitude_kf(x, Q, None, np.zeros(3), np.zeros(3), p.with_fixes("repair_covariance"))
    assert res.repaired and np.all(np.isfinite(res.x_hat)) and np.all(np.linalg.eigvalsh(res.Q_kf) > 0)
