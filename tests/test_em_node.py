"""The virtual EM behind the real bus and the real link, in fast mode: sensors over Zenoh, thrusters back to the
rig, telemetry and commands over fsw_link on a python-can virtual bus (one process, as the embedded testbed).

The rig side is the real rig node (rig/node.py, the fast-mode clock master); the EM reads the sim/ sensor keys
directly (no source routing here), and the testbed side of the link is a plain fsw_link.Link.
"""
import threading
import time

import can
import numpy as np
import pytest

import fsw_link
from bridge import Deployment, Node, SimClock, free_loopback_port
from bridge import messages as m
from bridge.interlock import InterlockAuthority, InterlockConfig
from rig import RigConfig, TruthSim
from rig.node import RigNode
from rig.em import load_fswparam, quat_z
from rig.em.computer import EmClock, EmComputer
from rig.em.node import EmProcess
from rig.em.sim_loop import fly
from rig.em.quat import angle_between


class RigBench:
    """The real rig node (TruthSim, fast-mode clock master) and the testbed's side of the link: truth recorded
    from the bus, the EM's missing channels forwarded to it as link injections when ``inject``, and the thrust
    interlock's authority judging the simulated chamber, as the router does (its permits let the rig fire)."""

    def __init__(self, make_node, cfg: RigConfig, ground, inject: bool):
        self.node = make_node("rig")
        self.rig = RigNode(self.node, cfg, fast=True, camera=False)
        route = make_node("route", clock=lambda n: SimClock(n, participant=False))
        authority = InterlockAuthority(route, InterlockConfig(), lambda: "sim")
        route.subscribe(route.keys.pressure("sim"), lambda msg, _k: authority.on_pressure("sim", msg),
                        m.ChamberPressure)
        self.truth: list[m.TruthAttitude] = []
        self.node.subscribe(self.node.keys.truth("sim"), lambda msg, _k: self.truth.append(msg), m.TruthAttitude)
        if inject:
            for face in cfg.em.missing_faces:
                self.node.subscribe(self.node.keys.sun(face, "sim"), lambda msg, _k: ground.send(
                    "INJ_SUN", {"face": msg.face, "active": 1, "sunsensor_raw": msg.voltage_mv}), m.SunSensor)
                self.node.subscribe(self.node.keys.gyro(face, "sim"), lambda msg, _k: ground.send(
                    "INJ_GYRO", {"face": msg.face, "active": 1, "gy_gyro_out": msg.rate_rad_s}), m.Gyro)

    def run(self, duration_s: float) -> None:
        self.rig.run(duration_s, threading.Event(), participants=("em",))


@pytest.fixture
def wire():
    """Both ends of the EM link on one python-can virtual channel."""
    chan = f"em-test-{id(object()):x}"
    em_side = fsw_link.Link(fsw_link.open_transport(f"can:virtual:{chan}"))
    ground = fsw_link.Link(fsw_link.open_transport(f"can:virtual:{chan}"))
    yield em_side, ground
    em_side.close()
    ground.close()


def fly_over_bus(make_node, wire, cfg, param, duration_s, before=None, inject=False, flight=None):
    em_link, ground = wire
    testbed = RigBench(make_node, cfg, ground, inject)
    em_node = make_node("em")
    clock = SimClock(em_node)
    computer = EmComputer(param, cfg.em, clock=EmClock(3.0, 20e-6), **({"flight": flight} if flight else {}))
    process = EmProcess(computer, em_node, em_link, clock, sensors="sim")
    time.sleep(0.5)  # let the sessions learn each other's subscribers, or early messages are dropped
    out = {}

    def em() -> None:
        out["n"] = process.run(threading.Event(), duration_s)
        em_node.close()  # its liveliness token goes: the clock master stops waiting for it

    th = threading.Thread(target=em)
    th.start()
    if before:
        before()
    testbed.run(duration_s)
    clock.stop()  # testbed time ends with the rig's run: a cycle still waiting for it is not run
    th.join(30)
    assert not th.is_alive()
    return computer, testbed, em_node, out["n"]


def test_static_ad_through_bus_and_link(make_node, wire):
    em_link, ground = wire
    cfg = RigConfig.from_dict({"sim": {"seed": 0}, "disturbances": {"vacuum": False}})
    p = load_fswparam().with_(att_quat0=quat_z(np.radians(120.0)), control_enabled=False)
    computer, testbed, em_node, n = fly_over_bus(make_node, wire, cfg, p, 120.0)
    assert n in (240, 241)  # 2 Hz for 120 s (by a clock 20 ppm fast, cycle 240 falls 2.4 ms before the end)
    truth = testbed.truth[-1]
    assert np.degrees(angle_between(computer.fsw.att_quat, np.array(truth.q))) < 1.0
    assert np.degrees(abs(computer.fsw.body_rates[2] - truth.w[2])) < 0.05
    # the EM reads only its fitted faces (2, 3, 4) from the bus: the rig's other faces are heard and ignored
    assert computer.latch.ignored_unfitted > 0 and np.all(computer.fsw.sunsensor_raw[[0, 1, 5]] == 0)
    assert np.all(computer.fsw.sunsensor_raw[[2, 3, 4]] > 0) and np.linalg.norm(computer.fsw.B_magnetometer) > 1e-5
    # telemetry: every record of every cycle, decodable, estimate matching the FSW's
    recs = list(ground.records(timeout=0.2))
    names = [r.name for r in recs]
    for name in ("TLM_STATUS", "TLM_SENSORS", "TLM_MEASUREMENT", "TLM_ESTIMATE", "TLM_GUIDANCE", "TLM_CONTROL"):
        assert names.count(name) == n
    last = [r for r in recs if r.name == "TLM_ESTIMATE"][-1]
    assert np.allclose(last.array("att_quat"), computer.fsw.att_quat, atol=1e-4)
    status = [r for r in recs if r.name == "TLM_STATUS"]
    assert status[1].values["fsw_time"] - status[0].values["fsw_time"] == pytest.approx(0.5)
    assert ground.stats.out_of_sequence == 0 and ground.stats.records_skipped == 0
    assert em_node.counters["fsw_cycles"] == n


def test_rate_nulling_brakes_the_rig_through_bus_and_link(make_node, wire):
    # thruster commands go to the rig over the bus; missing sensors come in as link injections (start of 5.3.1)
    em_link, ground = wire
    cfg = RigConfig.from_dict({"sim": {"seed": 0}, "initial": {"rate_deg_s": 2.0}})
    # with the port's fixes: the listing faults every allocation on the rig (test_em_closed_loop_sim); the injected
    # faces are read on top of the EM's own 3 and 4
    p = load_fswparam().with_fixes()
    computer, testbed, _, n = fly_over_bus(make_node, wire, cfg, p, 120.0, inject=True)
    t = np.array([x.t for x in testbed.truth])
    rates = np.array([x.rate_deg_s for x in testbed.truth])
    stop = t[np.argmax(rates < 0)]
    assert rates[0] > 1.9 and 70.0 < stop < 90.0  # ~0.026 deg/s^2 at full thrust: 2 deg/s gone in ~77 s
    # the same flight without bus or link (rig/em/sim_loop) agrees: the wire only quantises
    ref = fly(TruthSim(cfg), EmComputer(p, cfg.em, clock=EmClock(3.0, 20e-6)), 120.0, inject_missing=True)
    ref_stop = ref.t[np.argmax(ref.rate_deg_s < 0)]
    print(f"\nrate nulling over bus+link: braked to 0 at {stop:.2f} s; in-process {ref_stop:.2f} s")
    assert abs(ref_stop - stop) < 2.0
    assert abs(ref.rate_deg_s[-1] - rates[-1]) < 0.1
    assert computer.latch.read()[0][0] > 0 or computer.latch.read()[0][1] > 0  # injected faces 0/1 reached the FSW
    ctl = [r for r in ground.records(timeout=0.2) if r.name == "TLM_CONTROL"]
    assert len(ctl) == n and max(r.values["thr_cmd_1"] for r in ctl) > 0.99


def _two_runs(cfg, p, flights, duration_s):
    """The same fast-mode run over bus and link once per flight code: (final state, covariance, telemetry)."""
    runs = []
    for k, flight in enumerate(flights):
        dep = Deployment(rendezvous=f"tcp/127.0.0.1:{free_loopback_port()}")
        nodes: list[Node] = []
        chan = f"em-det-{k}-{id(runs):x}"
        wire = (fsw_link.Link(fsw_link.open_transport(f"can:virtual:{chan}")),
                fsw_link.Link(fsw_link.open_transport(f"can:virtual:{chan}")))
        try:
            def make(name: str, **kw) -> Node:
                nodes.append(Node(name, dep, **kw))
                return nodes[-1]

            computer, _, em_node, _ = fly_over_bus(make, wire, cfg, p, duration_s, flight=flight)
            tlm = [(r.name, dict(r.values)) for r in wire[1].records(timeout=0.2)]
            runs.append((computer.fsw.att_quat.copy(), computer.fsw.Q_kf.copy(), tlm))
            assert em_node.counters["sensor_wait_timeouts"] == 0
        finally:
            for n in nodes:
                n.close()
            for w in wire:
                w.close()
    return runs


def test_fast_mode_fsw_is_deterministic():
    """Same seed, same FSW run: it sees sensors by testbed time, not by delivery order (rig/em/computer.py; Zenoh
    runs each subscription on its own thread). Control off, so the rig's own command timing plays no part."""
    cfg = RigConfig.from_dict({"sim": {"seed": 3}, "initial": {"rate_deg_s": 1.0}})
    p = load_fswparam().with_(control_enabled=False)
    runs = _two_runs(cfg, p, (None, None), 20.0)
    sensors = [[tuple(v.values()) for name, v in r[2] if name == "TLM_SENSORS"] for r in runs]
    assert len(sensors[0]) >= 39 and sensors[0] == sensors[1]
    assert np.array_equal(runs[0][0], runs[1][0]) and np.array_equal(runs[0][1], runs[1][1])


@pytest.mark.parametrize("procedure", ["ad-static", "rate-nulling"])
def test_c_and_python_flight_code_give_the_same_telemetry(procedure):
    """`hil em --fsw c` and `--fsw python` in listing mode: the same fast-mode run over bus and link, the same
    telemetry, record for record (the flight codes agree to ~1e-15, below the dictionary's resolution). ad-static:
    at rest facing the lamp, control off, the filter started 120 deg and 0.5 deg/s off; rate nulling: 2 deg/s,
    control on, the listing's allocation faulting on the x/y torque every cycle, as on the EM. The EM's own sensors
    only: link injections arrive asynchronously, and a thruster command can land a 10 ms step late on the rig
    (rig/em/README.md), either of which makes even two runs of one flight code differ; the braking closed loop is
    compared in-process (test_em_closed_loop_sim.py)."""
    from rig.em.flight_c import CFlight

    if procedure == "ad-static":
        cfg = RigConfig.from_dict({"sim": {"seed": 4}, "disturbances": {"vacuum": False}})
        p = load_fswparam().with_(control_enabled=False, att_quat0=quat_z(np.radians(120.0)),
                                  body_rates0=[0.0, 0.0, np.radians(0.5)])
    else:
        cfg = RigConfig.from_dict({"sim": {"seed": 4}, "initial": {"rate_deg_s": 2.0}})
        p = load_fswparam()
    runs = _two_runs(cfg, p, (None, CFlight(p).tsat_gnc), 15.0)
    py, c = runs[0][2], runs[1][2]
    assert len(py) >= 6 * 29 and py == c
    assert np.allclose(runs[0][0], runs[1][0], rtol=0, atol=1e-12)
    if procedure == "rate-nulling":
        assert all(v["thr_cmd_0"] == v["thr_cmd_1"] == 0 for name, v in py if name == "TLM_CONTROL")  # never fires
        assert sum(v["fault"] for name, v in py if name == "TLM_STATUS") > 20


def test_commands_and_injections_over_the_link_and_garbage_survived(make_node, wire):
    em_link, ground = wire
    cfg = RigConfig.from_dict({"sim": {"seed": 1}})
    p = load_fswparam().with_(control_enabled=False)

    def before():
        ground.send("CMD_GROUND", {"ground_cmd_time": 2.0, "ground_cmd_num": 2, "ground_cmd_intarg": 0,
                                   "ground_cmd_dubarg1": 0.0, "ground_cmd_dubarg2": 0.0,
                                   "ground_cmd_dubarg3": float(quat_z(np.radians(15))[2]),
                                   "ground_cmd_dubarg4": float(quat_z(np.radians(15))[3])})
        ground.send("CMD_GROUND", {"ground_cmd_time": 0.0, "ground_cmd_num": 99, "ground_cmd_intarg": 0,
                                   "ground_cmd_dubarg1": 0.0, "ground_cmd_dubarg2": 0.0,
                                   "ground_cmd_dubarg3": 0.0, "ground_cmd_dubarg4": 0.0})  # no such command
        ground.send("INJ_SUN", {"face": 0, "active": 1, "sunsensor_raw": 33.0})
        ground.send("INJ_GYRO", {"face": 1, "active": 1, "gy_gyro_out": 0.002})
        ground.transport.send(can.Message(arbitration_id=0x7FF, data=b"\x01\x02", is_extended_id=False))  # garbage
        ground.transport.send(can.Message(arbitration_id=192, data=b"\xff" * 3, is_extended_id=False))  # short

    computer, _, em_node, n = fly_over_bus(make_node, wire, cfg, p, 6.0, before)
    assert np.allclose(computer.fsw.att_quat_cmd, quat_z(np.radians(15)), atol=1e-6)
    assert computer.fsw.sunsensor_raw[0] == pytest.approx(33.0)
    assert computer.fsw.gy_gyro_out[1] == pytest.approx(0.002, abs=1e-5)  # DBC LSB 1.5e-5
    assert sum(computer.rejected.values()) == 1 and em_node.counters["em_record_rejected"] == 1
    assert em_link.stats.unknown_ids + em_link.stats.malformed_lengths == 2
    status = [r for r in ground.records(timeout=0.2) if r.name == "TLM_STATUS"]
    assert status[-1].values["gnd_cmd_executed"] == 1 and status[-1].values["last_gnd_cmd_num"] == 2


def test_hil_em_process_over_a_pty_in_real_time(deployment):
    """`hil em --serial PTY` as its own process: telemetry at the 2 Hz cycle rate, clean exit after --duration."""
    from conftest import spawn_hil

    bus, slave = fsw_link.open_pty()
    ground = fsw_link.Link(bus)
    proc = spawn_hil("em", "--serial", slave, "--duration", "3", "--clock-offset", "100",
                     "--rendezvous", deployment.rendezvous)
    try:
        got = []
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and proc.poll() is None:
            got += [r for r in ground.records(timeout=0.2) if r.name == "TLM_STATUS"]
        got += [r for r in ground.records(timeout=0.5) if r.name == "TLM_STATUS"]
        out, err = proc.communicate(timeout=10)
    finally:
        proc.kill()
        ground.close()
    assert proc.returncode == 0, err
    assert 5 <= len(got) <= 7  # 2 Hz for 3 s
    times = [r.values["fsw_time"] for r in got]
    assert np.allclose(np.diff(times), 0.5) and times[0] == 0.0
    arrivals = np.array([r.t for r in got])
    assert 0.3 < np.median(np.diff(arrivals)) < 0.7  # paced by the wall clock
    assert ground.stats.crc_failures == 0 and ground.stats.out_of_sequence == 0


@pytest.mark.parametrize("fsw", ["python", "c"])
def test_hil_em_with_link_publishes_telemetry_and_takes_commands_from_the_bus(make_node, deployment, fsw):
    """`hil em --can virtual:X --with-link` (what the embedded testbed starts): the EM and the link node in one
    process; telemetry reaches the bus as EmStatus/EmAttitude, a GroundCommand on em/cmd reaches the FSW, with
    the Python port or the compiled listings (`--fsw c`) as the flight code."""
    from conftest import spawn_hil, wait_for

    probe = make_node("probe")
    status: list[m.EmStatus] = []
    attitude: list[m.EmAttitude] = []
    probe.subscribe(probe.keys.em_telemetry("status"), lambda msg, _k: status.append(msg), m.EmStatus)
    probe.subscribe(probe.keys.em_telemetry("attitude"), lambda msg, _k: attitude.append(msg), m.EmAttitude)
    proc = spawn_hil("em", "--can", f"virtual:em-{id(probe):x}", "--with-link", "--duration", "6", "--fsw", fsw,
                     "--rendezvous", deployment.rendezvous)
    try:
        wait_for(lambda: len(status) >= 2, timeout=20)
        q = quat_z(np.radians(30.0))
        probe.publish(probe.keys.em_cmd, m.GroundCommand(t=0.0, t_exec=0.0, command="ATT_QUAT",
                                                         args=tuple(float(v) for v in q)))
        wait_for(lambda: status and status[-1].last_gnd_cmd == 2, timeout=10)
        out, err = proc.communicate(timeout=20)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    assert all(s.source == "sim" for s in status) and attitude
    assert np.allclose(np.diff([s.fsw_time for s in status]), 0.5)


def test_hil_em_flies_the_chosen_estimator_in_fast_mode(make_node, deployment, tmp_path):
    """`hil em --estimator dmr --fast`: the EM process, lockstep with the rig node (the clock master), its
    telemetry on the bus carries dmr's estimates. On a rotating EM with its own sensors only, the thesis UKF
    ends tens of degrees off (tests/test_em_estimators.py); dmr's estimates follow the truth."""
    from conftest import spawn_hil

    rig_toml = tmp_path / "rot.rig.toml"
    rig_toml.write_text("[initial]\nrate_deg_s = 5.0\n")
    fswparam = tmp_path / "rot.fswparam.toml"
    fswparam.write_text("[cycle]\ncontrol_enabled = false\n")   # the spin is left alone, as ad-rotating does
    cfg = RigConfig.load(rig_toml)
    rig_node = make_node("rig")
    rig = RigNode(rig_node, cfg, fast=True, camera=False)
    truth: list[m.TruthAttitude] = []
    attitude: list[m.EmAttitude] = []
    rig_node.subscribe(rig_node.keys.truth("sim"), lambda msg, _k: truth.append(msg), m.TruthAttitude)
    probe = make_node("probe")
    probe.subscribe(probe.keys.em_telemetry("attitude"), lambda msg, _k: attitude.append(msg), m.EmAttitude)
    duration = 200.0
    proc = spawn_hil("em", "--can", f"virtual:em-{id(probe):x}", "--with-link", "--fast", "--sensors", "sim",
                     "--estimator", "dmr", "--rig-config", str(rig_toml), "--fswparam", str(fswparam),
                     "--duration", str(duration), "--rendezvous", deployment.rendezvous)
    try:
        rig.run(duration, threading.Event(), participants=("em",))
        out, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 0, err[-2000:]
    assert "dmr" in err, err[-2000:]             # the EM says which estimator flies
    assert len(attitude) > 0.8 * duration / 0.5, len(attitude)
    tt = np.array([x.t for x in truth])
    late = [a for a in attitude if a.t > duration - 30.0]
    at = [truth[min(int(np.searchsorted(tt, a.t)), len(truth) - 1)] for a in late]
    errs = [np.degrees(angle_between(np.array(a.q_est), np.array(x.q))) for a, x in zip(late, at)]
    rate_errs = [np.degrees(a.w_est[2] - x.w[2]) for a, x in zip(late, at)]
    assert np.median(errs) < 3.0 and np.max(np.abs(rate_errs)) < 0.05, (np.median(errs), np.max(rate_errs))
