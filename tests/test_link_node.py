"""The link as a bridge node: EM telemetry cycles become bridge messages, bus commands become EM records,
bad input is counted and reported; `hil link --serial` does the same from its own process over a pty."""

from __future__ import annotations

import itertools
import random
import signal
import threading

import can
import pytest

from bridge import messages as m
from conftest import linked, put_raw, spawn_hil, wait_for
from fsw_link import Dictionary, Link, Record, open_pty, open_transport
from fsw_link.bridge_map import BridgeMap, MapError
from fsw_link.node import LinkNode

DICTIONARY = Dictionary.load()
_channels = itertools.count()


def em_cycle(rng: random.Random, fsw_time: float) -> list[tuple[str, dict[str, float]]]:
    """One control cycle of telemetry as the EM sends it: TLM_STATUS first."""
    records = [(name, DICTIONARY.sample(name, rng)) for name in DICTIONARY.telemetry]
    records[0][1]["fsw_time"] = fsw_time
    assert records[0][0] == "TLM_STATUS"
    return records


class Listener:
    """A test node collecting telemetry and events."""

    def __init__(self, node):
        self.node, self.telemetry, self.events = node, {}, []
        node.subscribe(node.keys.em_telemetry("*"),
                       lambda msg, k: self.telemetry.setdefault(k.rsplit("/", 1)[-1], []).append(msg))
        node.subscribe(node.keys.session("event"), lambda msg, _k: self.events.append(msg), m.SessionEvent)


def warm_up(em: Link, listener: Listener) -> None:
    """Send until both directions are through (Zenoh subscriptions take a moment), then forget the probes."""
    rng = random.Random(0)
    wait_for(lambda: em.send("TLM_STATUS", DICTIONARY.sample("TLM_STATUS", rng)) is not None and listener.telemetry,
             every=0.1)
    probe = m.SensorInjection(t=0.0, channel="mag", face=0, values=[], active=False)
    wait_for(lambda: listener.node.publish(listener.node.keys.em_inject, probe) or em.recv(timeout=0.1), every=0.1)
    list(em.records(timeout=0.3))
    listener.telemetry.clear()
    listener.events.clear()


@pytest.fixture
def running(make_node):
    """(em Link, LinkNode, Listener) with the link node running over a python-can virtual bus."""
    channel = f"can:virtual:link-node-{next(_channels)}"
    em = Link(open_transport(channel), DICTIONARY)
    link_node = LinkNode(make_node("link", heartbeat_s=0.2), open_transport(channel), source="sim")
    listener = Listener(make_node("listener"))
    stop = threading.Event()
    thread = threading.Thread(target=link_node.run, args=(stop,))
    thread.start()
    warm_up(em, listener)
    yield em, link_node, listener
    stop.set()
    thread.join()
    link_node.close()
    em.close()


def test_a_telemetry_cycle_becomes_the_four_em_messages(running):
    em, link_node, listener = running
    rng = random.Random(21)
    cycles = [em_cycle(rng, 10.0 + 0.5 * k) for k in range(3)]
    published = link_node.link.stats.records_published
    seqs = [[em.send(name, values) for name, values in cycle] for cycle in cycles]
    wait_for(lambda: all(len(listener.telemetry.get(k, [])) == 3 for k in ("status", "sensors", "attitude", "control")))
    records = {name: Record(name, values) for name, values in cycles[-1]}
    status, attitude, control = (listener.telemetry[k][-1] for k in ("status", "attitude", "control"))
    assert status.fsw_time == attitude.fsw_time == control.fsw_time == 11.0
    assert status.source == "sim" and status.seq == seqs[-1][0]
    assert attitude.q_est == tuple(records["TLM_ESTIMATE"].array("att_quat"))
    assert attitude.q_meas == tuple(records["TLM_MEASUREMENT"].array("att_quat_meas"))
    assert control.thruster_cmd == records["TLM_CONTROL"].array("thr_cmd")
    assert control.alloc_fault == bool(int(records["TLM_STATUS"].values["fault"]) & 1)
    wait_for(lambda: link_node.node.health().counters.get("link_records_published")
             == published + 3 * len(DICTIONARY.telemetry))


def test_ppu_frames_round_trip_through_the_link(running, make_node):
    """TLM_PPU from the virtual EM's own PPU model (an arc on thruster 0) over the virtual bus becomes PpuTelemetry on
    hw/actuator/ppu, value for value within the DBC's steps; a PpuCommand on the bus reaches the EM as CMD_PPU."""
    from rig.em.computer import EmComputer
    from rig.em.fswparam import load_fswparam
    from rig.faults import Fault

    em, link_node, listener = running
    got: list[m.PpuTelemetry] = []
    listener.node.subscribe(listener.node.keys.ppu("hw"), lambda msg, _k: got.append(msg), m.PpuTelemetry)
    linked(link_node.node, link_node.node.keys.ppu("hw"))  # one TLM_PPU: put before the listener is known, it is gone
    computer = EmComputer(load_fswparam(None))
    computer.inject_fault(Fault("thruster/0", "arc", 0.0, 10.0, 2.0e-3))
    for num, intarg, level in ((4, 0, 0.0), (1, 1, 0.6)):  # CONTROL off, THRUSTLEVEL thruster 1 at 0.6
        computer.handle("CMD_GROUND", {"ground_cmd_time": 0.0, "ground_cmd_num": num, "ground_cmd_intarg": intarg,
                                       "ground_cmd_dubarg1": level, "ground_cmd_dubarg2": 0.0,
                                       "ground_cmd_dubarg3": 0.0, "ground_cmd_dubarg4": 0.0})
    for _ in range(4):  # two seconds of 2 Hz cycles: the level rises, the polarity reverses
        computer.cycle()
    sent = dict(computer.telemetry())
    for name, values in computer.telemetry():
        em.send(name, values)
    wait_for(lambda: got)
    ppu, rec = got[-1], Record("TLM_PPU", sent["TLM_PPU"])
    assert len(ppu.voltage_v) == 6 and ppu.source == "sim"
    assert ppu.voltage_v == pytest.approx(rec.array("ppu_voltage"), abs=0.05)
    assert ppu.current_a == pytest.approx(rec.array("ppu_current"), abs=0.5e-6)
    assert ppu.thrust_est_n == pytest.approx(rec.array("thrust_est"), abs=0.5e-8)
    assert ppu.polarity == [int(p) for p in rec.array("polarity")] and ppu.polarity[1] in (1, -1)
    assert ppu.hv_enabled == [True] * 6
    assert ppu.current_a[0] == pytest.approx(2.0e-3, abs=1e-6)        # the arc: no emission, 2 mA
    assert abs(ppu.voltage_v[1]) > 1000.0 and ppu.current_a[1] > 100e-6 and ppu.thrust_est_n[1] > 10e-6
    # HV off from the bus: the link sends CMD_PPU, the EM's PPU obeys, its next TLM_PPU reads HV off and no emission
    off = m.PpuCommand(t=0.0, hv_on=False, operator="test")
    wait_for(lambda: listener.node.publish(listener.node.keys.ppu_cmd, off) or
             [r for r in em.records(timeout=0.1) if r.name == "CMD_PPU"], every=0.1)
    computer.handle("CMD_PPU", {"hv_on": 0.0})
    computer.cycle()
    got.clear()
    for name, values in computer.telemetry():
        em.send(name, values)
    wait_for(lambda: got)
    assert got[-1].hv_enabled == [False] * 6 and not any(got[-1].current_a) and not any(got[-1].thrust_est_n)


def test_a_cycle_missing_a_record_publishes_only_what_it_can(running):
    em, link_node, listener = running
    rng = random.Random(22)
    for k in range(2):
        for name, values in em_cycle(rng, 1.0 + k):
            if not (k == 0 and name == "TLM_ESTIMATE"):  # lost in cycle 0: attitude must not mix cycles 0 and 1
                em.send(name, values)
    wait_for(lambda: len(listener.telemetry.get("control", [])) == 2)
    assert [a.fsw_time for a in listener.telemetry["attitude"]] == [2.0]


def test_a_record_beyond_its_message_range_is_refused_and_the_link_carries_on(running):
    em, link_node, listener = running
    rng = random.Random(23)
    for k in range(2):
        for name, values in em_cycle(rng, 1.0 + k):
            if k == 0 and name == "TLM_ESTIMATE":
                values["Q_kf_trace"] = 1.0e20  # the dictionary carries it; EmAttitude declares at most 1e12
            em.send(name, values)
    wait_for(lambda: link_node.node.counters.get("link_telemetry_refused") == 1)
    wait_for(lambda: any(e.kind == "link_telemetry_refused" and "TLM_ESTIMATE" in e.text for e in listener.events))
    wait_for(lambda: [a.fsw_time for a in listener.telemetry.get("attitude", [])] == [2.0])  # the next cycle still comes


def test_bus_commands_and_injections_reach_the_em_as_records(running):
    em, link_node, listener = running
    pub = listener.node
    pub.publish(pub.keys.em_cmd, m.GroundCommand(t=1.0, t_exec=30.0, command="ATT_QUAT", args=(0.0, 0.0, 0.6, 0.8)))
    pub.publish(pub.keys.em_inject, m.SensorInjection(t=1.0, channel="sun", face=3, values=[41.5]))
    pub.publish(pub.keys.em_inject, m.SensorInjection(t=1.0, channel="mag", face=0, values=[0.0, 0.0, 4.5e-5]))
    pub.publish(pub.keys.em_inject, m.SensorInjection(t=1.0, channel="gyro", face=1, values=[], active=False))
    got = []
    wait_for(lambda: got.extend(em.records(timeout=0.05)) or len(got) >= 4)
    by_name = {r.name: r.values for r in got}
    assert by_name["CMD_GROUND"]["ground_cmd_num"] == 2 and by_name["CMD_GROUND"]["ground_cmd_time"] == 30.0
    assert [by_name["CMD_GROUND"][f"ground_cmd_dubarg{i}"] for i in (1, 2, 3, 4)] == pytest.approx([0, 0, 0.6, 0.8])
    assert by_name["INJ_SUN"] == {"face": 3, "active": 1, "sunsensor_raw": pytest.approx(41.5)}
    assert by_name["INJ_MAG"]["B_magnetometer_2"] == pytest.approx(4.5e-5) and by_name["INJ_MAG"]["active"] == 1
    assert by_name["INJ_GYRO"]["active"] == 0 and by_name["INJ_GYRO"]["face"] == 1


def test_bad_commands_are_counted_and_reported_not_sent(running):
    em, link_node, listener = running
    pub = listener.node
    # One after the other: the rejection events are rate-limited per kind, and the two keys' subscribers run on
    # their own threads, so sent together the injection's event could be the one that goes out.
    pub.publish(pub.keys.em_cmd, m.GroundCommand(t=1.0, t_exec=0.0, command="SELF_DESTRUCT"))
    wait_for(lambda: link_node.node.counters["link_commands_rejected"] == 1)
    wait_for(lambda: any("SELF_DESTRUCT" in e.text for e in listener.events))
    # A face beyond 0..5 is beyond what SensorInjection declares: no node publishes it, and the link refuses it raw.
    put_raw(pub, pub.keys.em_inject, b'{"type":"cmd.inject","t":1.0,"source":"sim","channel":"sun","face":9,'
                                     b'"values":[10.0],"active":true}')
    wait_for(lambda: link_node.node.counters["decode_errors"] == 1)
    assert list(em.records(timeout=0.2)) == []


def test_link_errors_show_in_health_and_one_summary_event(running):
    em, link_node, listener = running
    for _ in range(5):
        em.transport.send(can.Message(arbitration_id=0x7EE, data=bytes(8), is_extended_id=False))
    wait_for(lambda: link_node.node.health().counters.get("link_unknown_ids") == 5)  # after report()
    wait_for(lambda: any(e.kind == "link_errors" and e.data.get("unknown_ids") == 5 for e in listener.events))


def test_map_errors_name_the_file_and_key(tmp_path):
    text = BridgeMap.load().path.read_text()
    bad = tmp_path / "map.toml"
    bad.write_text(text.replace('q_est = "TLM_ESTIMATE.att_quat_*"', 'q_est = "TLM_ESTIMATE.att_quaternion_*"'))
    with pytest.raises(MapError, match=r"map\.toml: \[telemetry\.attitude\] q_est: record TLM_ESTIMATE has no signal"):
        BridgeMap.load(bad)
    bad.write_text(text.replace('w_est = "TLM_ESTIMATE.body_rates_*"', 'w_est = "TLM_ESTIMATE.att_quat_*"'))
    with pytest.raises(MapError, match=r"\[telemetry\.attitude\] does not fit EmAttitude"):
        BridgeMap.load(bad)


@pytest.mark.timeout(60)
def test_hil_link_over_a_pty_from_its_own_process(make_node, deployment):
    bus, slave = open_pty()
    em = Link(bus, DICTIONARY)
    listener = Listener(make_node("listener"))
    proc = spawn_hil("link", "--serial", slave, "--rendezvous", deployment.rendezvous, "--source", "hw")
    try:
        rng = random.Random(23)
        k = itertools.count()
        # send cycles until the link node is up and they arrive (it needs a moment to start)
        wait_for(lambda: [em.send(n, v) for n, v in em_cycle(rng, float(next(k)))] and "attitude" in listener.telemetry,
                 timeout=30, every=0.2)
        assert listener.telemetry["status"][-1].source == "hw"
        pub = listener.node
        pub.publish(pub.keys.em_cmd, m.GroundCommand(t=1.0, t_exec=0.0, command="ESTIMATOR", int_arg=1))  # not thrust-making: no interlock permit needed
        got = []
        wait_for(lambda: got.extend(em.records(timeout=0.05)) or any(r.name == "CMD_GROUND" for r in got))
        assert [r.values["ground_cmd_num"] for r in got if r.name == "CMD_GROUND"] == [5]
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=10)
        em.close()
    assert proc.returncode == 0, proc.stderr.read()


def test_hil_link_refuses_a_missing_port_with_a_clear_message(deployment):
    proc = spawn_hil("link", "--serial", "/dev/no-such-tty", "--rendezvous", deployment.rendezvous)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 2 and "/dev/no-such-tty" in err


def test_a_dead_serial_line_is_reported_and_the_reopened_one_carries_on(make_node):
    old_em_bus, old_slave = open_pty()
    new_em_bus, new_slave = open_pty()  # where the "replugged" adapter shows up
    link_node = LinkNode(make_node("link"), open_transport(f"serial:{old_slave}"),
                         reopen=lambda stats: open_transport(f"serial:{new_slave}", stats))
    listener = Listener(make_node("listener"))
    stop = threading.Event()
    thread = threading.Thread(target=link_node.run, args=(stop,))
    thread.start()
    new_em = Link(new_em_bus, DICTIONARY)
    try:
        warm_up(Link(old_em_bus, DICTIONARY), listener)
        old_em_bus.shutdown()  # the far end vanishes: reads on the slave fail with EIO
        wait_for(lambda: any(e.kind == "link_transport_failed" for e in listener.events))
        wait_for(lambda: any(e.kind == "link_transport_reopened" for e in listener.events))
        rng = random.Random(24)
        wait_for(lambda: new_em.send("TLM_STATUS", DICTIONARY.sample("TLM_STATUS", rng)) is not None
                 and "status" in listener.telemetry, every=0.1)
        assert link_node.node.counters["link_transport_errors"] >= 1
    finally:
        stop.set()
        thread.join()
        link_node.close()
        new_em.close()
