"""Thrusters: PPU quantisation, first-order rise, and the torque they put into the dynamics."""
import math

import pytest

from rig.config import RigConfig
from rig.truth import TruthSim


def test_commands_are_quantised_to_16_bits_and_clipped():
    sim = TruthSim()
    sim.command_thrusters([0.123456789, 7.0])
    assert sim.thrusters.commands[0] * 65535 == pytest.approx(round(0.123456789 * 65535), abs=1e-9)
    assert sim.thrusters.commands[1] == 1.0
    sim.command_thrusters([-1.0, float("nan")])
    assert sim.thrusters.commands == [0.0, 0.0]
    with pytest.raises(ValueError):
        sim.command_thrusters([0.0, 0.0, 0.0])


@pytest.mark.parametrize("tau", [0.15, 0.4])
def test_thrust_rises_with_the_configured_time_constant(tau):
    units = [{"tau_s": tau}, {"direction": [0, -1, 0], "tau_s": tau}]
    cfg = RigConfig.from_dict({"em": {"thrusters": {"units": units}}, "disturbances": {"random_walk_Nm_per_sqrt_s": 0.0}})
    sim = TruthSim(cfg)
    sim.command_thrusters([1.0, 0.0])
    steps = round(tau / sim.dt)
    for _ in range(steps):
        sim.step()
    assert sim.thrusters.levels[0] == pytest.approx(1.0 - math.exp(-1.0), rel=1e-9)   # 63 % at t = tau
    # The body integrates the rising torque: w(t) = (T/I) (t - tau (1 - exp(-t/tau))), 1 uN m full torque.
    for _ in range(round(2.0 / sim.dt) - steps):
        sim.step()
    t, izz = 2.0, cfg.body.inertia()[2][2]
    assert sim.body.w[2] == pytest.approx(1e-6 / izz * (t - tau * (1 - math.exp(-t / tau))), rel=1e-9)


def test_weak_and_failed_thrusters():
    sim = TruthSim(RigConfig.from_dict({"faults": [
        {"target": "thruster/0", "kind": "weak", "value": 0.5, "start_s": 0.0, "end_s": 1.0},
        {"target": "thruster/0", "kind": "failed", "start_s": 1.0}]}))
    sim.command_thrusters([1.0, 0.0])
    for _ in range(99):
        sim.step()
    assert sim.thrusters.thrusts_N()[0] == pytest.approx(0.5 * 20e-6 * sim.thrusters.levels[0])
    for _ in range(5):
        sim.step()
    assert sim.thrusters.thrusts_N()[0] == 0.0 and sim.thrusters.torque == (0.0, 0.0, 0.0)


def test_misalignment_tilts_the_force():
    cfg = RigConfig.from_dict({"em": {"thrusters": {"units": [{"misalignment_deg": [10.0, 0.0, 0.0]}]}}})
    g = TruthSim(cfg).thrusters.geometry[0]
    assert g.direction == pytest.approx((0.0, math.cos(math.radians(10)), math.sin(math.radians(10))))
    assert g.full_torque_Nm[2] == pytest.approx(1e-6 * math.cos(math.radians(10)))
