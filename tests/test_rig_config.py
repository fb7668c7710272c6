"""Config loading: defaults, overrides, and errors naming the file and the key."""
import pytest

from rig.config import ConfigError, RigConfig


def test_file_overrides_only_what_it_names(tmp_path):
    p = tmp_path / "rig.toml"
    p.write_text('[sim]\nmode = "free"\n[gyros]\nnoise_deg_s = 0.2\n[camera]\nwidth = 320\n')
    cfg = RigConfig.load(p)
    assert cfg.sim.mode == "free" and cfg.gyros.noise_deg_s == 0.2 and cfg.gyros.rate_hz == 10.0
    assert cfg.camera == {"width": 320} and cfg.source == str(p)


@pytest.mark.parametrize("text, key", [
    ('[sim]\nmode = "spin"\n', "sim.mode"),
    ("[em]\ngyro_range_deg_s = -1\n", "em.gyro_range_deg_s"),
    ("[lamp]\ncolour = 1\n", "lamp.colour"),
    ('[sun_sensors]\nc_mV = "42"\n', "sun_sensors.c_mV"),
    ("[em]\npanel_to_face = [0, 0, 1, 2, 3, 4]\n", "em.panel_to_face"),
    ("[body]\ninertia_kgm2 = [1, 0, 0, 0, -1, 0, 0, 0, 1]\n", "body.inertia_kgm2"),
    ('[[faults]]\ntarget = "gyro/7"\nkind = "dead"\n', "faults[0].target"),
    ('[[faults]]\ntarget = "thruster/4"\nkind = "failed"\n', "faults[0].target"),
    ("[sim\n", ""),
])
def test_bad_values_name_file_and_key(tmp_path, text, key):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ConfigError) as e:
        RigConfig.load(p)
    assert e.value.key == key and str(p) in str(e.value)


def test_missing_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        RigConfig.load(tmp_path / "nope.toml")


def test_shipped_example_loads():
    from pathlib import Path

    cfg = RigConfig.load(Path(__file__).resolve().parents[1] / "rig" / "examples" / "static_ad_test.toml")
    assert cfg.disturbances.vacuum is False and cfg.magnetometer.field_frame == "sbf" and cfg.camera == {"fps": 30.0}
