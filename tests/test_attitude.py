"""The attitude toolkit (bridge/attitude.py) against independent computations: scipy's Rotation (scalar-last
quaternions, as the thesis), and the thesis's sign conventions (lab -> SBF; error = conj(reference) (x) attitude)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bridge.attitude import attitude_error, converged_s, quat_z, wrap, yaw

RNG = np.random.default_rng(13)
RANDOM_Q = Rotation.random(200, random_state=13).as_quat()  # scalar last (x, y, z, w)


def test_quat_z_is_scipys_rotation_about_z() -> None:
    for angle in np.linspace(-7.0, 7.0, 29):
        expected = Rotation.from_euler("z", angle).as_quat()
        q = np.array(quat_z(angle))
        assert np.allclose(q, expected) or np.allclose(q, -expected)


def test_quat_z_turns_a_lab_vector_into_sbf_as_lab_to_sbf() -> None:
    """Lab -> SBF: the body turned +90 deg about Z sees the lab's +X along its own -Y."""
    a_lab_to_sbf = Rotation.from_quat(quat_z(math.pi / 2)).as_matrix().T
    assert np.allclose(a_lab_to_sbf @ [1.0, 0.0, 0.0], [0.0, -1.0, 0.0])


def test_yaw_is_the_azimuth_of_sbf_x_in_the_lab() -> None:
    for q in RANDOM_Q:
        x_axis_in_lab = Rotation.from_quat(q).as_matrix()[:, 0]
        assert yaw(tuple(q)) == pytest.approx(math.atan2(x_axis_in_lab[1], x_axis_in_lab[0]), abs=1e-12)
    expected = Rotation.from_quat(RANDOM_Q).as_euler("ZYX")[:, 0]
    assert np.allclose(yaw(RANDOM_Q), expected)  # N x 4 at once, the same figures


def test_yaw_inverts_quat_z_beyond_half_a_turn() -> None:
    for angle in (-3.0, -1.0, 0.0, 1.0, 3.0, 3.5, 6.0, 10.0):
        assert wrap(yaw(quat_z(angle)) - angle) == pytest.approx(0.0, abs=1e-12)
    assert yaw(quat_z(math.radians(190.0))) == pytest.approx(math.radians(-170.0))  # folded, not 190


@pytest.mark.parametrize("angle, period, expected", [(190.0, 360.0, -170.0), (-190.0, 360.0, 170.0),
                                                     (180.0, 360.0, -180.0), (720.5, 360.0, 0.5),
                                                     (3 * math.pi / 2, 2 * math.pi, -math.pi / 2)])
def test_wrap_folds_into_half_a_period_either_side(angle: float, period: float, expected: float) -> None:
    assert wrap(angle, period) == pytest.approx(expected)
    assert np.allclose(wrap(np.array([angle, angle + period]), period), expected)


def test_attitude_error_is_scipys_relative_rotation() -> None:
    q, ref = RANDOM_Q[:100], RANDOM_Q[100:]
    relative = Rotation.from_quat(ref).inv() * Rotation.from_quat(q)  # conj(ref) (x) q
    err = attitude_error(q, ref)
    assert np.allclose(np.abs(err), relative.magnitude())
    rotvec_z = relative.as_rotvec()[:, 2]
    assert np.all(np.sign(err[np.abs(rotvec_z) > 1e-9]) == np.sign(rotvec_z[np.abs(rotvec_z) > 1e-9]))
    assert attitude_error(tuple(q[0]), tuple(ref[0])) == pytest.approx(err[0])  # one at a time, the same


@pytest.mark.parametrize("reference, attitude, error", [(10, 15, 5), (15, 10, -5), (179, -179, 2), (-179, 179, -2),
                                                        (0, 0, 0)])
def test_attitude_error_is_attitude_minus_reference_about_z(reference: float, attitude: float, error: float) -> None:
    """The thesis's q_err = conj(q_cmd) (x) q: positive when the attitude is ahead of the reference about +Z, so an
    estimate's error is estimate minus truth and a control error attitude minus command."""
    got = attitude_error(quat_z(math.radians(attitude)), quat_z(math.radians(reference)))
    assert math.degrees(got) == pytest.approx(error, abs=1e-9)


def test_attitude_error_ignores_the_quaternion_sign_and_counts_tilt() -> None:
    q = quat_z(0.3)
    assert attitude_error(tuple(-c for c in q), q) == pytest.approx(0.0, abs=1e-12)
    tilt = Rotation.from_euler("x", 3.0, degrees=True).as_quat()
    assert abs(math.degrees(attitude_error(tuple(tilt), (0.0, 0.0, 0.0, 1.0)))) == pytest.approx(3.0)


def test_converged_is_the_time_from_which_every_later_sample_is_ok() -> None:
    t = np.arange(10.0)
    err = np.array([5, 4, 0.5, 3, 0.5, 0.4, 0.3, 0.2, 0.1, 0.1])
    assert converged_s(t, err < 1.0) == 4.0
    assert converged_s(t, err < 1.0, t0=2.0) == 2.0
    assert converged_s(t, err < 10.0, t0=3.0) == 0.0  # ok from the start, measured from t0
    assert converged_s(t, err < 0.1) is None  # the last sample is not
    assert converged_s(t, np.append(err[:-1], np.nan) < 1.0) is None  # a NaN error is never converged
    assert converged_s([], []) is None
