"""One model of the EM (bridge/em_model.py), read from one rig config by every node: a four-thruster EM is
simulated with four thrusters, drawn with four, routed against its own sensor ranges, and an operator abort with
no procedure running commands all four off (not the testbed configuration's two)."""

from __future__ import annotations

import subprocess
from pathlib import Path

from bridge import messages as m
from bridge.em_model import EMConfig
from bridge.routing import RoutingConfig, within_limits
from conftest import run_hil, spawn_hil, wait_for
from dashboard.config import load_config
from rig.config import RigConfig
from rig.truth import TruthSim

FOUR_THRUSTERS = """\
# Two pairs about Z: thrusters 0 and 2 torque +Z, 1 and 3 torque -Z.
[em]
gyro_range_deg_s = 75.0
[[em.thrusters.units]]
position_m = [0.05, 0.0, 0.0]
direction = [0.0, 1.0, 0.0]
[[em.thrusters.units]]
position_m = [0.05, 0.0, 0.0]
direction = [0.0, -1.0, 0.0]
[[em.thrusters.units]]
position_m = [-0.05, 0.0, 0.0]
direction = [0.0, -1.0, 0.0]
[[em.thrusters.units]]
position_m = [-0.05, 0.0, 0.0]
direction = [0.0, 1.0, 0.0]
"""


def four_thruster_config(tmp_path: Path) -> Path:
    path = tmp_path / "four.rig.toml"
    path.write_text(FOUR_THRUSTERS)
    return path


def test_every_reader_sees_the_same_four_thrusters(tmp_path: Path) -> None:
    path = four_thruster_config(tmp_path)
    em = EMConfig.load(path)
    assert em.n_thrusters == 4 and em == RigConfig.load(path).em
    sim = TruthSim(RigConfig.load(path))
    assert [round(g.full_torque_Nm[2] * 1e6, 9) for g in sim.thrusters.geometry] == [1.0, -1.0, 1.0, -1.0]
    dash = load_config(None, em)
    assert len(dash.em.thrusters.units) == 4
    assert [u.position_m for u in dash.em.thrusters.units] == [u.position_m for u in sim.cfg.em.thrusters.units]
    # The router judges a hardware gyro against this EM's range, not a constant of its own.
    fast = m.Gyro(t=0.0, source="hw", face=2, rate_rad_s=1.0)  # 57 deg/s
    assert within_limits(fast, RoutingConfig.for_em(em).em) == ""
    assert "gyro reads" in within_limits(fast, RoutingConfig.for_em(EMConfig()).em)


def test_an_abort_with_no_procedure_running_stops_every_thruster_of_the_model(tmp_path: Path, make_node,
                                                                               deployment) -> None:
    operator = make_node("operator")
    commands: list[m.GroundCommand] = []
    operator.subscribe(operator.keys.em_cmd, lambda c, _k: commands.append(c), m.GroundCommand)
    manager = spawn_hil("session-manager", "--rig-config", str(four_thruster_config(tmp_path)),
                        "--recordings", str(tmp_path), *deployment.to_args())
    try:
        def abort() -> bool:
            operator.publish(operator.keys.session("operator"),
                             m.OperatorCommand(t=0.0, action="abort", args={}, operator="ci"))
            return len(commands) >= 5
        wait_for(abort, timeout=60, every=1.0)  # repeated until the manager is up and subscribed
    finally:
        manager.terminate()
        try:
            manager.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            manager.kill()
            manager.communicate()
    first = commands[:5]
    assert [(c.command, c.int_arg) for c in first] == [("CONTROL", 0), ("THRUSTLEVEL", 0), ("THRUSTLEVEL", 1),
                                                        ("THRUSTLEVEL", 2), ("THRUSTLEVEL", 3)]
    assert all(c.args[0] == 0.0 for c in first[1:])


def test_a_bad_em_table_is_refused_naming_the_file_and_key(tmp_path: Path) -> None:
    bad = tmp_path / "bad.rig.toml"
    bad.write_text("[em]\n[[em.thrusters.units]]\ndirection = [0, 0, 0]\n")
    out = run_hil("session-manager", "--rig-config", str(bad))
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert "bad.rig.toml" in out.stderr and "em.thrusters.units[0].direction" in out.stderr
