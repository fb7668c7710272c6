"""Sensor models against their datasheet parameters over long samples (thesis 2.1)."""
import math

import numpy as np
import pytest

from rig.config import GyroConfig, MagnetometerConfig, RigConfig, SunSensorConfig
from bridge.attitude import quat_z
from rig.lamp import Lamp
from rig.sensors import Gyros, Magnetometer, SunSensors
from rig.truth import TruthSim

DEG = math.pi / 180


def _rng(seed=1):
    return np.random.default_rng(seed)


def test_gyro_white_noise_rms_matches_the_datasheet():
    gyros = Gyros(GyroConfig(bias_sigma_deg_s=0.0, bias_drift_deg_s_per_sqrt_s=0.0), _rng())
    x = np.array([gyros.measure((0.0, 0.0, 0.0)) for _ in range(5000)]) / DEG   # 30000 samples
    assert np.sqrt(np.mean(x ** 2)) == pytest.approx(0.14, rel=0.05)


def test_gyro_measures_rate_about_its_face_normal_with_bias():
    gyros = Gyros(GyroConfig(noise_deg_s=0.0, bias_drift_deg_s_per_sqrt_s=0.0, resolution_deg_s=0.0), _rng())
    w = (0.01, -0.02, 0.03)
    out = gyros.measure(w)
    assert np.array(out) - np.array(gyros.bias_rad_s) == pytest.approx([0.01, -0.02, 0.03, -0.01, 0.02, -0.03])


def test_gyro_quantises_to_resolution_and_saturates_at_range():
    res = 0.00458 * DEG
    gyros = Gyros(GyroConfig(bias_sigma_deg_s=0.0, bias_drift_deg_s_per_sqrt_s=0.0), _rng())
    for v in np.concatenate([gyros.measure((0.0, 0.0, 0.05)) for _ in range(50)]):
        assert v / res == pytest.approx(round(v / res), abs=1e-6)
    fast = gyros.measure((0.0, 0.0, 30 * DEG))           # beyond the +-20 deg/s range
    top = math.floor(20.0 / 0.00458) * res
    assert fast[2] == pytest.approx(top) and fast[5] == pytest.approx(-top)
    assert abs(fast[2]) <= 20 * DEG


def _far_lamp_sensors(**over):
    """Lamp 100 m away, so the 5 cm face offset shifts beta by < 0.03 deg: the pure cosine law."""
    cfg = SunSensorConfig(ref_distance_m=100.0, adc_bits=0, reflection_depth=0.0,
                          motion_blind_rate_deg_s=math.inf, **over)
    lamp = Lamp(RigConfig.from_dict({"lamp": {"distance_m": 100.0, "azimuth_deg": 180.0}}).lamp).state(0.0)
    return SunSensors(cfg, 0.1, _rng()), lamp


@pytest.mark.parametrize("beta_deg", [0.0, 20.0, 45.0, 60.0, 80.0])
def test_sun_sensor_follows_the_cosine_law_on_average(beta_deg):
    sensors, lamp = _far_lamp_sensors()
    q = quat_z(beta_deg * DEG)      # face 3 (-X) faces the lamp at angle 0
    v = np.array([sensors.measure(q, (0.0, 0.0, 0.0), lamp)[3] for _ in range(2000)])
    signal = v.mean() - 12.0              # ambient bias 12 mV
    assert signal == pytest.approx(42.0 * math.cos(beta_deg * DEG), rel=0.05)


def test_sun_sensor_beyond_field_of_view_reads_only_ambient():
    sensors, lamp = _far_lamp_sensors(noise_mV=0.0)
    v = sensors.measure(quat_z(0.0), (0.0, 0.0, 0.0), lamp)
    assert v[3] == pytest.approx(54.0, rel=2e-3) and v[0] == v[1] == v[2] == v[4] == v[5] == pytest.approx(12.0)


def test_sun_sensor_adc_quantises_and_clips_at_full_scale():
    cfg = SunSensorConfig()                             # 10 bits over 3300 mV
    lsb = 3300.0 / 1024
    sensors = SunSensors(cfg, 0.1, _rng())
    lamp = Lamp(RigConfig().lamp).state(0.0)
    for v in sensors.measure(quat_z(0.3), (0.0, 0.0, 0.0), lamp):
        assert v / lsb == pytest.approx(round(v / lsb), abs=1e-9)
    bright = Lamp(RigConfig.from_dict({"lamp": {"intensity": 1000.0}}).lamp).state(0.0)
    assert sensors.measure(quat_z(0.0), (0.0, 0.0, 0.0), bright)[3] == pytest.approx(1023 * lsb)


def test_sun_sensor_inverse_square_with_lamp_distance():
    sensors, _ = _far_lamp_sensors(noise_mV=0.0, ambient_bias_mV=0.0)
    near = Lamp(RigConfig.from_dict({"lamp": {"distance_m": 50.0}}).lamp).state(0.0)
    assert sensors.measure(quat_z(0.0), (0.0, 0.0, 0.0), near)[3] == pytest.approx(42.0 * (100 / 49.95) ** 2)  # face 5 cm nearer


def test_edge_reflection_and_spin_blind_the_em_sensors():
    sensors = SunSensors(SunSensorConfig(), 0.1, _rng())
    lamp = Lamp(RigConfig().lamp).state(0.0)
    still = (0.0, 0.0, 0.0)
    facing = sensors.illumination_mV(quat_z(0.0), still, lamp)[3][0]
    edge_on = sensors.illumination_mV(quat_z(45 * DEG), still, lamp)[3][0]
    assert edge_on < 0.5 * 42.0 * math.cos(45 * DEG)          # the edge eats the light (5.2.3)
    spinning = sensors.illumination_mV(quat_z(0.0), (0.0, 0.0, 45 * DEG), lamp)[3][0]
    assert spinning < 0.15 * facing                            # blind at 45 deg/s (6.1.2)


def test_magnetometer_reads_the_fed_field_in_sbf_with_resolution():
    mag = Magnetometer(MagnetometerConfig(field_uT=(20.0, 0.0, 50.0)), _rng())
    x = np.array([mag.measure(quat_z(math.pi / 2)) for _ in range(3000)]) * 1e6
    assert x.mean(axis=0) == pytest.approx([0.0, -20.0, 50.0], abs=0.35)   # within half a 0.7 uT step
    assert np.allclose(x / 0.7, np.round(x / 0.7), atol=1e-6)


def test_sensor_rates_and_latency():
    cfg = RigConfig.from_dict({"gyros": {"latency_s": 0.05}, "sun_sensors": {"rate_hz": 5.0}})
    ticks = TruthSim(cfg).run(2.0)
    count = {k: sum(r.kind == k for t in ticks for r in t.readings) for k in ("sun", "gyro", "mag")}
    assert count == {"sun": 6 * 10, "gyro": 6 * 20, "mag": 200}     # t = 0 .. 1.99 s
    gyro = [r for t in ticks for r in t.readings if r.kind == "gyro"]
    assert all(r.t - r.t_sample == pytest.approx(0.05) for r in gyro)
    assert all(abs(r.t - t.t) < 1e-9 for t in ticks for r in t.readings)
