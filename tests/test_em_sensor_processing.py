"""gnc_process_ss / gnc_process_gyro against A.2.4-A.2.8 with hand-worked voltages."""
import numpy as np
import pytest

from rig.em import gnc_process_gyro, gnc_process_ss, load_fswparam

ALL = (0, 1, 2, 3, 4, 5)


@pytest.fixture(scope="module")
def param():
    return load_fswparam().with_(ss_channels_used=ALL, ss_full_scale_mV=42.0, ss_thresh=0.4)


def volts(**faces: float) -> np.ndarray:
    v = np.zeros(6)
    for k, mv in faces.items():
        v[int(k[1:])] = mv
    return v


def test_single_face_gives_its_negative_normal(param):
    valid, s = gnc_process_ss(volts(f3=42.0), param)
    assert valid and np.allclose(s, [-1.0, 0.0, 0.0])


def test_two_faces_give_the_cosine_direction(param):
    # Sun 30 deg from -X toward -Y: cos 30 on face 3, cos 60 on face 4 (V = C cos beta, eq. 2.1)
    valid, s = gnc_process_ss(volts(f3=42.0 * np.cos(np.radians(30)), f4=42.0 * 0.5), param)
    assert valid
    assert np.allclose(s, [-np.cos(np.radians(30)), -0.5, 0.0])


def test_opposite_face_rule_takes_the_brighter(param):
    # faces 0 and 3 cannot both see the Sun: the brighter wins, with the sign of its normal
    _, s = gnc_process_ss(volts(f0=20.0, f3=30.0, f1=25.0), param)
    assert s[0] < 0 and s[1] > 0
    assert np.isclose(s[0] / s[1], -30.0 / 25.0)
    _, s = gnc_process_ss(volts(f0=30.0, f3=20.0, f1=25.0), param)
    assert s[0] > 0 and np.isclose(s[0] / s[1], 30.0 / 25.0)


def test_component_below_threshold_is_zeroed(param):
    # face 4 at 0.3 < ss_thresh = 0.4: only the X component survives
    valid, s = gnc_process_ss(volts(f3=40.0, f4=0.3 * 42.0), param)
    assert valid and np.allclose(s, [-1.0, 0.0, 0.0])


def test_nothing_above_threshold_is_no_measurement(param):
    valid, s = gnc_process_ss(volts(f0=12.0, f1=12.0, f2=12.0, f3=12.0, f4=12.0, f5=12.0), param)
    assert not valid and np.all(s == 0.0)


def test_c_listing_rejects_a_short_vector(param):
    # The C (not the pseudocode) rejects |sunvec| <= 0.3 before normalising: thresh 0.2, one reading at 0.25
    p = param.with_(ss_thresh=0.2)
    valid, s = gnc_process_ss(volts(f3=0.25 * 42.0), p)
    assert not valid and np.all(s == 0.0)
    valid, _ = gnc_process_ss(volts(f3=0.35 * 42.0), p)
    assert valid


def test_em_ignores_channels_it_does_not_use():
    p = load_fswparam()  # EM default: only sensors 3 and 4 (5.1.3)
    assert p.ss_channels_used == (3, 4)
    valid, _ = gnc_process_ss(volts(f0=42.0), p)
    assert not valid
    valid, s = gnc_process_ss(volts(f0=42.0, f4=42.0), p)
    assert valid and np.allclose(s, [0.0, -1.0, 0.0])


def test_gyro_passthrough_and_em_remap(param):
    raw = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    flight = param.with_(gyro_axis_channel=(0, 1, 2), gyro_axis_sign=[1.0, 1.0, 1.0])
    assert np.allclose(gnc_process_gyro(raw, flight), [0.1, 0.2, 0.3])  # A.4: body_rates = gy_gyro_out
    em = load_fswparam()  # gyro 3 measures about -X, gyro 4 about -Y, gyro 2 about +Z
    assert np.allclose(gnc_process_gyro(raw, em), [-0.4, -0.5, 0.3])


def test_injected_channels_are_read_on_the_em():
    # the EM's own configuration reads only 3 and 4; a channel the testbed injects is read as well
    from rig.em.computer import EmComputer

    em = EmComputer(load_fswparam())
    em.latch.inject("sun", 0, 42.0, True)
    em.cycle()
    assert em.fsw.valid_sunvec_meas and np.allclose(em.fsw.sunvec_meas, [1.0, 0.0, 0.0])
    em.latch.inject("sun", 0, 0.0, False)  # released: back to the EM's own (absent) sensor
    em.cycle()
    assert not em.fsw.valid_sunvec_meas
