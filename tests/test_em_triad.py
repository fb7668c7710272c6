"""gnc_TRIAD recovers a known attitude from two exact vector pairs (A.3.4 steps 31-39)."""
import numpy as np
import pytest

from rig.em import gnc_TRIAD, quat_z
from rig.em.quat import angle_between, dcm_to_quat, quat_to_dcm


def random_quat(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return q if q[3] >= 0 else -q


@pytest.mark.parametrize("seed", range(5))
def test_recovers_random_attitude(seed):
    rng = np.random.default_rng(seed)
    q = random_quat(rng)
    a = quat_to_dcm(q)
    b_ref = rng.normal(size=3)
    b_ref /= np.linalg.norm(b_ref)
    s_ref = rng.normal(size=3)
    s_ref /= np.linalg.norm(s_ref)
    q_meas = gnc_TRIAD(3e-5 * (a @ b_ref), a @ s_ref, b_ref, s_ref)  # magnetometer in tesla: only direction counts
    assert angle_between(q_meas, q) < 1e-9
    assert q_meas[3] >= 0


@pytest.mark.parametrize("angle_deg", [0.0, 37.0, -120.0, 179.9, 180.0])
@pytest.mark.parametrize("shepperd", [False, True])
def test_rig_geometry_about_z(angle_deg, shepperd):
    # field fed along +Z (5.2.1), lamp on lab -X; the listing's 1/(4 q4) fails at 180 deg, Shepperd does not
    th = np.radians(angle_deg)
    q = quat_z(th)
    a = quat_to_dcm(q)
    s_ref = np.array([-1.0, 0.0, 0.0])
    q_meas = gnc_TRIAD(np.array([0.0, 0.0, 1.0]), a @ s_ref, np.array([0.0, 0.0, 1.0]), s_ref, shepperd=shepperd)
    if angle_deg == 180.0 and not shepperd:
        assert not np.all(np.isfinite(q_meas))
        return
    assert angle_between(q_meas, q) < (1e-9 if shepperd or angle_deg < 179 else 1e-6)
    assert np.all(np.isfinite(q_meas))


def test_sun_parallel_to_field_is_nan_or_no_measurement():
    z = np.array([0.0, 0.0, 1.0])
    assert np.all(np.isnan(gnc_TRIAD(z, z, z, np.array([1.0, 0.0, 0.0]))))  # the listing's 0/0
    assert gnc_TRIAD(z, z, z, np.array([1.0, 0.0, 0.0]), degenerate_no_meas=True) is None
    assert gnc_TRIAD(np.zeros(3), np.array([1.0, 0, 0]), z, np.array([1.0, 0, 0]), degenerate_no_meas=True) is None


def test_dcm_quat_round_trip_matches_wertz_when_q4_dominates():
    q = np.array([0.1, -0.2, 0.3, 0.9])
    q /= np.linalg.norm(q)
    a = quat_to_dcm(q)
    q4 = 0.5 * np.sqrt(1 + np.trace(a))  # Wertz p.415 as in the C
    wertz = np.array([a[1, 2] - a[2, 1], a[2, 0] - a[0, 2], a[0, 1] - a[1, 0], 0.0]) / (4 * q4)
    wertz[3] = q4
    assert np.allclose(dcm_to_quat(a), wertz)
    assert np.allclose(dcm_to_quat(a), q)
