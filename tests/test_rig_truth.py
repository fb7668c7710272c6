"""TruthSim as a whole: determinism for a seed, faults, lamp path, EM panel map."""
import math

import pytest

from rig.config import RigConfig
from bridge.em_model import EMConfig
from rig.faults import Fault
from rig.truth import TruthSim


def _busy_run(seed: int):
    cfg = RigConfig.from_dict({"disturbances": {"vacuum": False}, "lamp": {"path_rate_deg_s": 3.0},
                               "faults": [{"target": "sun/3", "kind": "noise", "value": 2.0, "start_s": 1.0}]})
    sim = TruthSim(cfg, seed=seed)
    out = []
    for k in range(1500):
        if k == 200:
            sim.command_thrusters([0.7, 0.1])
        if k == 700:
            sim.inject(Fault("gyro/2", "bias", 3.0, 6.0, 0.01))
        out.append(sim.step())
    return out


def test_same_seed_same_run_bit_for_bit():
    a, b = _busy_run(7), _busy_run(7)
    assert a == b
    assert a != _busy_run(8)


def _values(ticks, kind, face):
    return [(r.t, r.value) for t in ticks for r in t.readings if r.kind == kind and r.face == face]


def test_sensor_faults_dead_stuck_bias_delay():
    faults = [{"target": "gyro/2", "kind": "dead", "start_s": 1.0, "end_s": 2.0},
              {"target": "gyro/3", "kind": "stuck", "start_s": 1.0},
              {"target": "sun/3", "kind": "bias", "value": 100.0, "start_s": 1.0},
              {"target": "mag", "kind": "delay", "value": 0.25, "start_s": 1.0}]
    ticks = TruthSim(RigConfig.from_dict({"faults": faults, "initial": {"rate_deg_s": 2.0}})).run(3.0)
    g2 = _values(ticks, "gyro", 2)
    assert all(v == 0.0 for t, v in g2 if 1.0 <= t < 2.0) and all(v != 0.0 for t, v in g2 if t >= 2.0)
    g3 = {v for t, v in _values(ticks, "gyro", 3) if t >= 1.0}
    assert len(g3) == 1
    sun = _values(ticks, "sun", 3)
    assert min(v for t, v in sun if t >= 1.0) > 100.0 > max(v for t, v in sun if t < 1.0)
    mag = [r for t in ticks for r in t.readings if r.kind == "mag"]
    assert {round(r.t - r.t_sample, 9) for r in mag} == {0.0, 0.25}
    events = [(f.target, e, t.t) for t in ticks for f, e in t.fault_events]
    assert ("gyro/2", "start", 1.0) in events and ("gyro/2", "end", 2.0) in events


def test_bad_fault_is_refused_with_a_reason():
    sim = TruthSim()
    with pytest.raises(ValueError, match="does not apply"):
        sim.inject(Fault("sun/1", "weak", 0.0, 1.0, 0.5))
    sim.inject(Fault("camera", "blackout", 1.0, 2.0))
    assert not sim.faults.camera_blackout(0.5) and sim.faults.camera_blackout(1.5)


def test_clearing_a_fault_ends_it_now():
    sim = TruthSim()
    sim.inject(Fault("gyro/4", "dead", 0.0))
    sim.run(1.0)
    sim.clear_faults("gyro/4")
    ticks = sim.run(1.0)
    assert ("gyro/4", "end") in [(f.target, e) for t in ticks for f, e in t.fault_events]
    assert all(v != 0.0 for _, v in _values(ticks, "gyro", 4))


def test_lamp_moves_on_its_circle_and_commands_reanchor_it():
    sim = TruthSim(RigConfig.from_dict({"lamp": {"path_rate_deg_s": 2.0, "azimuth_deg": 0.0}}))
    sim.run(10.0)
    assert sim.lamp.state(sim.t).azimuth_deg == pytest.approx(20.0)
    sim.command_lamp(path_rate_deg_s=0.0)
    sim.run(5.0)
    assert sim.lamp.state(sim.t).azimuth_deg == pytest.approx(20.0)
    assert sim.lamp.state(sim.t).position_m == pytest.approx((math.cos(math.radians(20)),
                                                              math.sin(math.radians(20)), 0.0))


def test_static_test_geometry_face3_sees_the_lamp():
    # 5.2.1: at rest with face 3 (-X) toward the lamp, only sun sensor 3 is lit above the ambient bias.
    ticks = TruthSim(RigConfig.from_dict({"sun_sensors": {"noise_mV": 0.0}})).run(0.05)
    sun = {r.face: r.value for r in ticks[0].readings if r.kind == "sun"}
    assert sun[3] > 50.0 and all(sun[f] < 15.0 for f in (0, 1, 2, 4, 5))


def test_em_panel_map_swaps_panels_0_and_3():
    em = EMConfig()
    assert em.face_of_panel(0) == 3 and em.face_of_panel(3) == 0 and em.panel_of_face(3) == 0
    assert em.missing_faces == (0, 1, 5)
