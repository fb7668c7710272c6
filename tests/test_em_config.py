"""fswparam TOML validation and the ground-command table: both file formats and fsw_gnd_cmd's timing."""
from pathlib import Path

import numpy as np
import pytest

from rig.em import (CommandTable, FswConfigError, FswState, GroundCommand, fsw_gnd_cmd, load_command_script,
                    load_fswparam, read_fswcmd, tsat_gnc)
from rig.em.guidance import ATT_QUAT, BODY_RATES, CONTROL, ESTIMATOR, THRUSTLEVEL


def test_defaults_load_and_are_consistent():
    p = load_fswparam()
    assert p.cyc_period == 0.5 and p.num_thr == 2 and p.W_kf.shape == (7, 7)
    assert np.allclose(p.thr_torque_uvecs @ [0, 0, 1], [1, -1])  # testbed pair about Z (Fig. 3-2)


@pytest.mark.parametrize("text,key", [
    ("[control]\nK_p = 'big'\n", "control.K_p"),
    ("[ukf]\nR_diag = [1, 2]\n", "ukf.R_diag"),
    ("[thrusters]\ntorque_mag = [1e-6]\n", "thrusters.torque_mag"),
    ("[thrusters]\ntorque_uvecs = [[0, 0, 2], [0, 0, -1]]\n", "thrusters.torque_uvecs"),
    ("[triad]\nsunvec_actual = [0, 0, 1]\n", "triad.sunvec_actual"),
    ("[control]\nK_q = 1\n", "control.K_q"),
    ("[cycle]\ncyc_period = -1\n", "cycle.cyc_period"),
    ("[sun_sensors]\nchannels_used = [7]\n", "sun_sensors.channels_used"),
    ("[ukf\n", "not valid TOML"),
])
def test_bad_override_names_file_and_key(tmp_path, text, key):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(FswConfigError) as e:
        load_fswparam(f)
    assert str(f) in str(e.value) and key in str(e.value)


def test_override_merges_over_defaults(tmp_path):
    f = tmp_path / "fast.toml"
    f.write_text("[cycle]\ncyc_period = 0.1\n[sun_sensors]\nchannels_used = [0, 1, 2, 3, 4, 5]\n")
    p = load_fswparam(f)
    assert p.cyc_period == 0.1 and p.ss_channels_used == (0, 1, 2, 3, 4, 5) and p.K_p == load_fswparam().K_p


def test_missing_key_without_defaults(tmp_path):
    f = tmp_path / "partial.toml"
    f.write_text("[cycle]\ncyc_period = 0.1\n")
    with pytest.raises(FswConfigError, match="missing"):
        load_fswparam(f, base=None)


# The thesis's sample (A.7.2) as fscanf reads it: 8-token records, one wrapped over two lines.
THESIS_FSWCMD = """
thr_0_on 90000 1 0 0 0 0 0
thr_1_on 90000 1 1 0 0 0 0
att_quat 300 2 0 0.254290931636596 0.254290931636596
   -0.888675218933228 0.284479523745629
"""


def test_reads_the_thesis_table_format():
    cmds = read_fswcmd(THESIS_FSWCMD)
    assert [c.num for c in cmds] == [THRUSTLEVEL, THRUSTLEVEL, ATT_QUAT]
    assert cmds[1].intarg == 1 and cmds[0].time == 90000.0
    assert np.allclose(cmds[2].dubargs, [0.254290931636596, 0.254290931636596, -0.888675218933228,
                                         0.284479523745629])


@pytest.mark.parametrize("text,what", [
    ("att_quat 300 2 0 1 0 0", "8-token"),
    ("att_quat soon 2 0 0 0 0 1", "record 1"),
    ("x 1 9 0 0 0 0 0", "unknown command number 9"),
    ("thr 1 1 5 0.5 0 0 0", "thruster 5"),
    ("thr 1 1 0 1.5 0 0 0", "outside 0..1"),
])
def test_bad_table_is_a_clear_error(text, what):
    with pytest.raises(FswConfigError, match=what):
        read_fswcmd(text, "cmds", load_fswparam())


def test_reads_the_toml_script(tmp_path):
    f = tmp_path / "slew.toml"
    f.write_text("""
[[command]]
time = 0.0
att_quat = [0, 0, 0, 1]
[[command]]
time = 10.0
body_rates = [0, 0, 0.01]
[[command]]
time = 20.0
thrust = {thruster = 1, level = 0.25}
[[command]]
time = 20.0
control = false
[[command]]
time = 30.0
estimator = false
""")
    cmds = load_command_script(f, load_fswparam())
    assert [c.num for c in cmds] == [ATT_QUAT, BODY_RATES, THRUSTLEVEL, CONTROL, ESTIMATOR]
    assert cmds[2].intarg == 1 and cmds[2].dubargs[0] == 0.25 and cmds[3].intarg == 0
    bad = tmp_path / "bad.toml"
    bad.write_text("[[command]]\ntime = 1\natt_quat = [0, 0, 1]\n")
    with pytest.raises(FswConfigError, match=r"command\[0\].att_quat"):
        load_command_script(bad)
    txt = tmp_path / "cmds.fswcmd"
    txt.write_text(THESIS_FSWCMD)
    assert len(load_command_script(txt)) == 3


def test_commands_execute_once_when_due():
    p = load_fswparam()
    fsw = FswState.initial(p)
    table = CommandTable([GroundCommand(1.0, BODY_RATES, 0, (0, 0, 0.02, 0)),
                          GroundCommand(1.0 + 1e-12, ATT_QUAT, 0, (0, 0, 2.0, 0))])  # eps slack
    fsw.time = 0.5
    assert fsw_gnd_cmd(fsw, table, p) == []
    fsw.time = 1.0
    assert len(fsw_gnd_cmd(fsw, table, p)) == 2
    assert np.allclose(fsw.body_rates_cmd, [0, 0, 0.02]) and np.allclose(fsw.att_quat_cmd, [0, 0, 2, 0])  # raw
    fixed = FswState.initial(p)
    fixed.time = 1.0
    fsw_gnd_cmd(fixed, CommandTable(table.commands), p.with_fixes("normalise_att_quat_cmd"))
    assert np.allclose(fixed.att_quat_cmd, [0, 0, 1, 0])
    fsw.body_rates_cmd = np.zeros(3)
    fsw.time = 5.0
    assert fsw_gnd_cmd(fsw, table, p) == [] and np.all(fsw.body_rates_cmd == 0)


def test_control_off_holds_ground_commanded_thrust():
    p = load_fswparam()
    fsw = FswState.initial(p)
    table = CommandTable([GroundCommand(0.0, CONTROL, 0), GroundCommand(0.0, THRUSTLEVEL, 0, (0.5, 0, 0, 0))])
    for _ in range(3):
        tsat_gnc(fsw, p, table)
    assert fsw.time == 1.5 and fsw.time_cntr == 3
    assert np.allclose(fsw.thr_cmd, [0.5, 0.0]) and np.allclose(fsw.M_tot, [0, 0, 0.5e-6])


def test_estimator_off_passes_measurements_through():
    p = load_fswparam()
    fsw = FswState.initial(p)
    table = CommandTable([GroundCommand(0.0, ESTIMATOR, 0)])
    fsw.sunsensor_raw = np.array([0, 0, 0, 42.0, 0, 0])
    fsw.gy_gyro_out = np.array([0, 0, 0.01, 0, 0, 0])
    tsat_gnc(fsw, p, table)  # the command executes after attitude determination ran with the filter
    tsat_gnc(fsw, p, table)
    assert not fsw.use_attitude_kf
    assert np.allclose(fsw.att_quat, fsw.att_quat_meas) and np.allclose(fsw.body_rates, [0, 0, 0.01])


def test_shipped_examples_load():
    here = Path(__file__).resolve().parents[1] / "rig" / "em" / "examples"
    slew = load_command_script(here / "slew_90deg.toml", load_fswparam())
    assert [c.num for c in slew] == [ATT_QUAT, BODY_RATES, ATT_QUAT] and slew[-1].time == 300.0
    thesis = load_command_script(here / "thesis_sample.fswcmd", load_fswparam())
    assert [c.label for c in thesis] == ["thr_0_on", "thr_1_on", "att_quat", "att_quat"]
