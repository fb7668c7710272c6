"""gnc_torque_cmd (eq. A.78, as the C listing) and gnc_thrust_alloc (A.6.4) on hand-worked cases."""
import numpy as np
import pytest

from rig.em import gnc_thrust_alloc, gnc_torque_cmd, load_fswparam, quat_z

SIX = [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]]


@pytest.fixture(scope="module")
def param():
    return load_fswparam().with_(K_p=2.0e-6, K_i=0.0, K_d=1.0e-4)


def test_pd_torque_for_a_known_error(param):
    th = np.radians(20.0)
    out = gnc_torque_cmd(quat_z(th), np.array([0, 0, 0.01]), quat_z(0.0), np.zeros(3), np.zeros(3), param)
    # q_err = conj(q_cmd) (x) q = quat_z(20 deg): tau_z = -2 K_p sin(10 deg) - K_d w (omega x I omega = 0 about Z)
    assert np.allclose(out.q_err, quat_z(th))
    assert np.isclose(out.torque_cmd[2], -2 * 2e-6 * np.sin(th / 2) - 1e-4 * 0.01)
    assert np.allclose(out.torque_cmd[:2], 0.0)


def test_thesis_slew_commands_torque_about_plus_z(param):
    # Table 4.1: face 0 toward the Sun, then command face 4 toward the Sun (90 deg about +Z); Fig. 4-20: +Z torque
    q0 = np.array([0.0, -0.3596, 0.8295, 0.4272])
    q_cmd = np.array([0.2542, 0.2542, -0.8886, 0.2844])
    out = gnc_torque_cmd(q0 / np.linalg.norm(q0), np.zeros(3), q_cmd / np.linalg.norm(q_cmd), np.zeros(3),
                         np.zeros(3), param)
    tau = out.torque_cmd
    assert tau[2] > 0 and abs(tau[2]) > 100 * np.linalg.norm(tau[:2])
    assert np.isclose(np.degrees(2 * np.arcsin(np.linalg.norm(out.q_err[:3]))), 90.0, atol=0.1)


def test_integral_term_runs_and_clamps(param):
    p = param.with_(K_i=1e-7, integ_limit=0.5)
    integ = np.zeros(3)
    q = quat_z(np.radians(-10.0))
    for _ in range(3):
        out = gnc_torque_cmd(q, np.zeros(3), quat_z(0.0), np.zeros(3), integ, p)
        integ = out.integ_term
    assert np.isclose(integ[2], 3 * 2 * np.sin(np.radians(-5)) * p.cyc_period)  # integ += 2 q_err dt
    start = integ
    for _ in range(100):
        integ = gnc_torque_cmd(q, np.zeros(3), quat_z(0.0), np.zeros(3), integ, p).integ_term
    assert integ[2] < -5.0  # the listing clamps from above only: a negative error winds up without bound
    integ = start
    for _ in range(100):
        integ = gnc_torque_cmd(q, np.zeros(3), quat_z(0.0), np.zeros(3), integ,
                               p.with_fixes("integ_clamp_both_ways")).integ_term
    assert np.isclose(integ[2], -0.5)  # departure integ_clamp_both_ways
    integ = gnc_torque_cmd(quat_z(np.radians(10.0)), np.zeros(3), quat_z(0.0), np.zeros(3), np.full(3, 0.49),
                           p).integ_term
    assert np.isclose(integ[2], 0.5)  # from above: the listing's clamp


def test_gyroscopic_coupling_term(param):
    inertia = np.array([[3e-3, 1e-4, 0], [1e-4, 2e-3, 0], [0, 0, 1e-3]])
    p = param.with_(inertia=inertia, K_p=0.0, K_d=0.0)
    w = np.array([0.1, -0.2, 0.3])
    out = gnc_torque_cmd(quat_z(0.0), w, quat_z(0.0), w, np.zeros(3), p)
    assert np.allclose(out.torque_cmd, np.cross(w, inertia @ w))


def test_allocation_reaches_torque_within_tolerance(param):
    p = param.with_(thr_torque_uvecs=SIX, thr_torque_mag=[1e-6] * 6, thr_alloc_tol=1e-10, thr_deadband=0.0)
    tau = np.array([2e-7, -3e-7, 1e-7])
    out = gnc_thrust_alloc(tau, p)
    assert out.fault is None
    assert np.linalg.norm(out.torque_thr - tau) < 1e-10
    assert np.allclose(out.thr_cmd, [0.2, 0, 0, 0.3, 0.1, 0])


def test_allocation_with_skewed_thrusters_iterates():
    # four thrusters whose torques are not mutually orthogonal but bound no half-space
    u = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float) / np.sqrt(3)
    p = load_fswparam().with_(thr_torque_uvecs=u, thr_torque_mag=[1e-6] * 4, thr_alloc_tol=1e-9, thr_alloc_maxiter=200)
    tau = np.array([1e-7, 2e-7, -5e-8])
    out = gnc_thrust_alloc(tau, p)
    assert out.fault is None and out.iterations > 3
    assert np.linalg.norm(out.torque_thr - tau) < 1e-9
    assert np.all(out.thr_cmd >= 0)


def test_saturation_scales_all_commands_keeping_direction(param):
    p = param.with_(thr_torque_uvecs=SIX, thr_torque_mag=[1e-6] * 6, thr_alloc_tol=1e-10)
    tau = np.array([4e-6, 2e-6, 0.0])
    out = gnc_thrust_alloc(tau, p)
    assert np.isclose(out.thr_cmd.max(), 1.0)
    assert np.allclose(out.thr_cmd, [1.0, 0, 0.5, 0, 0, 0])
    assert np.allclose(np.cross(out.torque_thr, tau), 0.0, atol=1e-20)


def test_testbed_pair_saturates_about_z(param):
    out = gnc_thrust_alloc(np.array([0, 0, -5e-6]), param)  # thrusters 0: +Z, 1: -Z, 1e-6 N m each
    assert np.allclose(out.thr_cmd, [0.0, 1.0]) and np.allclose(out.torque_thr, [0, 0, -1e-6])


def test_fault_when_no_thruster_torque_within_90_deg(param):
    p = param.with_(thr_torque_uvecs=[[0, 0, 1], [0, 1, 0]], thr_torque_mag=[1e-6, 1e-6])
    out = gnc_thrust_alloc(np.array([0, -1e-7, -1e-7]), p)
    assert out.fault == "THRUSTER_99"
    assert np.all(out.thr_cmd == 0) and np.all(out.torque_thr == 0)  # C: all commands 0 on the fault


def test_fault_when_torque_is_unreachable(param):
    # an X torque the Z pair cannot make: after the Z part, nothing projects positively on the X residual
    out = gnc_thrust_alloc(np.array([1e-7, 0, 1e-7]), param)
    assert out.fault == "THRUSTER_99" and np.all(out.thr_cmd == 0)
    # out of iterations before the tolerance: the C's THRUST ALLOCATION FAULT, all commands 0
    u = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float) / np.sqrt(3)
    p = param.with_(thr_torque_uvecs=u, thr_torque_mag=[1e-6] * 4, thr_alloc_maxiter=2)
    out = gnc_thrust_alloc(np.array([1e-7, 2e-7, -5e-8]), p)
    assert out.fault == "ALLOCATION" and out.iterations == 2 and np.all(out.thr_cmd == 0)


def test_ties_go_to_the_lowest_index(param):
    p = param.with_(thr_torque_uvecs=[[0, 0, 1], [0, 0, 1]], thr_torque_mag=[1e-6, 1e-6])
    out = gnc_thrust_alloc(np.array([0, 0, 5e-7]), p)
    assert np.allclose(out.thr_cmd, [0.5, 0.0])


def test_deadband_fires_nothing_below_threshold(param):
    p = param.with_(thr_deadband=2e-8)
    assert np.all(gnc_thrust_alloc(np.array([0, 0, 1.5e-8]), p).thr_cmd == 0)
    assert gnc_thrust_alloc(np.array([0, 0, 1.5e-8]), p).in_deadband
    assert np.isclose(gnc_thrust_alloc(np.array([0, 0, 3e-8]), p).thr_cmd[0], 0.03)
    assert np.isclose(gnc_thrust_alloc(np.array([0, 0, 1.5e-8]), param).thr_cmd[0], 0.015)  # off by default
