"""The bridge on real Zenoh sessions over loopback: round trips, a router relaying between client processes,
malformed payloads counted without losing the next message, and `hil list` following nodes' liveliness."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time

import zenoh

from bridge import Deployment, Node, SimClock, SimClockMaster
from bridge import messages as m
from conftest import ROOT, linked, put_raw, run_hil, spawn_hil, wait_for
from msg_examples import all_examples


def test_every_message_type_round_trips_over_zenoh(make_node) -> None:
    pub, sub = make_node("pub"), make_node("sub")
    got: list[tuple[str, m.Msg]] = []
    sub.subscribe(sub.keys.all, lambda msg, k: got.append((k, msg)))
    linked(pub, pub.keys.session("probe0"))
    sent = all_examples()
    for i, msg in enumerate(sent):
        pub.publish(pub.keys.session(f"probe{i}"), msg)
    wait_for(lambda: len([g for g in got if "/session/probe" in g[0]]) >= len(sent))
    received = {k: v for k, v in got if "/session/probe" in k}
    for i, msg in enumerate(sent):
        assert received[pub.keys.session(f"probe{i}")] == msg
    assert pub.counters["msgs_out"] >= len(sent) and sub.counters["decode_errors"] == 0


def test_malformed_payload_counted_and_next_delivered(make_node) -> None:
    node = make_node("victim")
    got: list[m.SunSensor] = []
    node.subscribe(node.keys.sun(1), lambda msg, _k: got.append(msg), m.SunSensor)
    events: list[m.SessionEvent] = []
    watcher = make_node("watcher")
    watcher.subscribe(watcher.keys.session("event"), lambda e, _k: events.append(e), m.SessionEvent)
    raw = zenoh.open(Deployment(connect=[node.deployment.rendezvous], mode="peer").zenoh_config())
    try:
        linked(node, node.keys.session("event"))  # its one decode_error event (throttled) must reach the watcher
        put_raw(raw, node.keys.sun(1), b"\x00\xffnot json")  # the raw session opened after the subscription
        put_raw(raw, node.keys.sun(1), m.encode(m.Gyro(t=1.0, face=1, rate_rad_s=0.1)))  # right JSON, wrong type
        good = m.SunSensor(t=2.0, face=1, voltage_mv=41.5)
        put_raw(raw, node.keys.sun(1), m.encode(good))
        wait_for(lambda: got)
    finally:
        raw.close()
    assert got == [good]
    assert node.counters["decode_errors"] == 2
    wait_for(lambda: any(e.kind == "decode_error" and e.node == "victim" for e in events))


def test_a_batch_arrives_as_its_messages_on_their_own_keys(make_node) -> None:
    """One put carries a batch; typed and raw subscribers see each message on its key, in order, its sequence
    counted in the ledger as if it had come alone; what a handler publishes answering a batch is one batch too;
    a malformed batch, or a batched message on a key outside the rig, is refused and counted."""
    pub, fwd, sub = make_node("pub"), make_node("fwd"), make_node("sub")
    sun: list[float] = []
    raw: list[str] = []
    echoes: list[float] = []
    sub.subscribe(sub.keys.sun(1), lambda msg, _k: sun.append(msg.t), m.SunSensor)
    sub.subscribe_raw(sub.keys.all, lambda k, _p: raw.append(k))
    sub.subscribe(sub.keys.truth(), lambda msg, _k: echoes.append(msg.t), m.TruthAttitude)
    fwd.subscribe(fwd.keys.gyro(2), lambda msg, _k: fwd.publish(fwd.keys.truth(), m.TruthAttitude(
        t=msg.t, q=(0, 0, 0, 1), w=(0, 0, 0), angle_deg=0.0, rate_deg_s=0.0)), m.Gyro)
    time.sleep(0.5)
    with pub.batch():
        for i in range(5):
            pub.publish(pub.keys.sun(1), m.SunSensor(t=float(i), face=1, voltage_mv=1.0))
            pub.publish(pub.keys.gyro(2), m.Gyro(t=float(i), face=2, rate_rad_s=0.0))
    wait_for(lambda: len(sun) == 5 and len(echoes) == 5)
    assert sun == [0.0, 1.0, 2.0, 3.0, 4.0] and echoes == sun
    assert [k for k in raw if "/batch/" in k] == []  # raw subscribers get the messages, never the envelope
    assert raw.count(pub.keys.sun(1)) == 5 and raw.count(pub.keys.gyro(2)) == 5
    assert pub.published[pub.keys.sun(1)] == 5 and fwd.published[fwd.keys.truth()] == 5
    handled, _published, _subs = sub.ledger()
    assert handled[sub.keys.sun(1)] == {"pub": 5} and handled[sub.keys.truth()] == {"fwd": 5}
    assert fwd.counters["batches_out"] == 1  # the five answers went out as one put
    session = zenoh.open(Deployment(connect=[sub.deployment.rendezvous], mode="peer").zenoh_config())
    try:
        time.sleep(0.3)
        put_raw(session, sub.keys.batch("evil"), b"[[1,2", attachment=b"|evil|0")
        put_raw(session, sub.keys.batch("evil"), b'[["elsewhere/sensor/sun/1", 1, {}]]', attachment=b"|evil|0")
        deep = 20_000  # a batched message nested past the decoder's recursion: refused, the node carries on
        put_raw(session, sub.keys.batch("evil"), b'[["' + sub.keys.sun(1).encode() + b'", 9, ' + b"[" * deep
                    + b"]" * deep + b"]]", attachment=b"|evil|0")
        wait_for(lambda: sub.counters["decode_errors"] >= 3)
        pub.publish(pub.keys.sun(1), m.SunSensor(t=5.0, face=1, voltage_mv=1.0))
        wait_for(lambda: len(sun) == 6)
    finally:
        session.close()
    assert sun[-1] == 5.0


PUBLISHER = """
import sys, time
from bridge import Deployment, Node, messages as m
node = Node("talker", Deployment(mode="client", connect=[sys.argv[1]]))
for i in range(200):
    node.publish(node.keys.truth("sim"), m.TruthAttitude(t=float(i), q=(0, 0, 0, 1), w=(0, 0, 0), angle_deg=i, rate_deg_s=0))
    time.sleep(0.05)
node.close()
"""


def test_router_relays_between_client_processes(endpoint: str) -> None:
    router = spawn_hil("router", "--listen", endpoint)
    talker = None
    try:
        assert "listening" in router.stdout.readline()
        talker = subprocess.Popen([sys.executable, "-c", PUBLISHER, endpoint], cwd=ROOT)
        out = run_hil("echo", "sim/truth/attitude", "--count", "3", "--json", "--connect", endpoint, "--timeout", "30")
        assert out.returncode == 0, out.stderr
        lines = [json.loads(x) for x in out.stdout.splitlines()]
        assert len(lines) == 3
        assert all(x["type"] == "truth.attitude" and x["key"] == "tsat/rig1/sim/truth/attitude" for x in lines)
        assert lines[1]["t"] > lines[0]["t"]
    finally:
        for p in (talker, router):
            if p:
                p.kill()
                p.wait()


STANDALONE = """
import sys, time
from bridge import Deployment, Node
node = Node("doomed", Deployment(rendezvous=sys.argv[1]), heartbeat_s=0.2)
node.count("widgets", 7)
print("up", flush=True)
time.sleep(600)
"""


def test_hil_list_follows_liveliness_through_sigkill(deployment: Deployment) -> None:
    host = Node("host", deployment)  # holds the rendezvous, as the supervisor would
    victim = subprocess.Popen([sys.executable, "-c", STANDALONE, deployment.rendezvous], cwd=ROOT,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert victim.stdout.readline().strip() == "up"
        listing = lambda: json.loads(run_hil("list", "--json", "--wait", "0.6",
                                             "--rendezvous", deployment.rendezvous).stdout)
        nodes = wait_for(lambda: (lambda n: n if "doomed" in n and n["doomed"] else None)(listing()), timeout=15)
        assert nodes["doomed"]["counters"]["widgets"] == 7
        assert "host" in nodes
        os.kill(victim.pid, signal.SIGKILL)
        victim.wait()
        t0 = time.monotonic()
        wait_for(lambda: "doomed" not in listing(), timeout=10)
        assert time.monotonic() - t0 < 5
    finally:
        victim.kill()
        host.close()


def test_fast_clock_is_lockstep(make_node) -> None:
    """The master never passes a time a participant still needs: each participant sees every one of its
    requested instants, in order, and the master's steps are gated by the slowest one."""
    master_node, a_node, b_node = make_node("rig"), make_node("em"), make_node("vision")
    master = SimClockMaster(master_node, participants=["em", "vision"])
    seen: dict[str, list[float]] = {"em": [], "vision": []}

    def follower(node: Node, period: float, work_s: float) -> None:
        clock = SimClock(node)
        t = 0.0
        while t < 2.0 - 1e-9:
            t = round(t + period, 9)
            assert clock.wait_until(t)
            seen[node.name].append(clock.now())
            time.sleep(work_s)

    threads = [threading.Thread(target=follower, args=(a_node, 0.5, 0.05)),
               threading.Thread(target=follower, args=(b_node, 0.1, 0.0))]
    for th in threads:
        th.start()
    steps = [round(0.01 * i, 9) for i in range(1, 201)]
    for t in steps:
        assert master.wait_until(t)
    for th in threads:
        th.join(10)
    master.stop()
    assert [round(x, 6) for x in seen["em"]] == [0.5, 1.0, 1.5, 2.0]
    assert [round(x, 6) for x in seen["vision"]] == [round(0.1 * i, 6) for i in range(1, 21)]


def test_fast_clock_settles_a_run_beside_the_steps_after_it(make_node) -> None:
    """After a participant's run the master steps on as soon as it has itself handled what the run sent it
    (SimClockMaster.overlap), but what those steps put, their clock included, goes out only once every node has
    handled the run: a slow handler of the run's message still sees the run's own instant when it is done."""
    rig, em, slow = make_node("rig"), make_node("em"), make_node("record")
    master = SimClockMaster(rig, participants=["em"])
    master.overlap(lambda: None)
    commands: list[float] = []
    rig.subscribe(rig.keys.thruster_cmd, lambda msg, _k: commands.append(msg.t), m.ThrusterCommand)
    slow_clock = SimClock(slow, participant=False)
    finished_at: list[tuple[float, float]] = []

    def handle(msg: m.SunSensor, _key: str) -> None:
        time.sleep(0.3)
        finished_at.append((msg.t, slow_clock.now()))

    slow.subscribe(slow.keys.sun(2, "hw"), handle, m.SunSensor)
    slow.start()
    em_clock = SimClock(em)
    linked(em, em.keys.thruster_cmd, em.keys.sun(2, "hw"))  # or early puts are gone

    def run() -> None:
        for t in (0.0, 0.5, 1.0):
            assert em_clock.wait_until(t)
            em.publish(em.keys.thruster_cmd, m.ThrusterCommand(t=t, levels=[0.0, 0.0]))
            em.publish(em.keys.sun(2, "hw"), m.SunSensor(t=t, source="hw", face=2, voltage_mv=1.0))
        em_clock.wait_until(9.0)

    th = threading.Thread(target=run, daemon=True)
    th.start()
    after_run: dict[float, tuple[frozenset[str] | None, list[float]]] = {}
    with rig.batch():
        for t in [round(0.01 * i, 9) for i in range(0, 121)]:
            assert master.wait_until(t)
            if t in (0.51, 1.01):
                after_run[t] = master.fence, list(commands)
    th.join(10)
    master.stop()
    for t, (fence, heard) in after_run.items():
        assert fence is not None and rig.keys.thruster_cmd in fence, (t, fence)
        assert heard[-1] == round(t - 0.01, 9)  # the run's command handled before the step after it
    assert finished_at == [(0.0, 0.0), (0.5, 0.5), (1.0, 1.0)]


def test_two_rigs_share_a_bus_without_crosstalk(deployment: Deployment) -> None:
    a, b = Node("rig", deployment, rig="chamberA"), Node("rig", deployment, rig="chamberB")
    try:
        got: dict[str, list[m.TruthAttitude]] = {"chamberA": [], "chamberB": []}
        for node in (a, b):
            node.subscribe(node.keys.all, lambda x, _k, r=node.keys.rig: got[r].append(x), m.TruthAttitude)
        time.sleep(0.3)
        for node, angle in ((a, 1.0), (b, 2.0)):
            node.publish(node.keys.truth("sim"), m.TruthAttitude(t=0.0, q=(0, 0, 0, 1), w=(0, 0, 0),
                                                                 angle_deg=angle, rate_deg_s=0.0))
        wait_for(lambda: got["chamberA"] and got["chamberB"])
        time.sleep(0.2)
        assert [x.angle_deg for x in got["chamberA"]] == [1.0]
        assert [x.angle_deg for x in got["chamberB"]] == [2.0]
    finally:
        a.close()
        b.close()


def test_zenoh_json5_config_passes_through(tmp_path, endpoint: str) -> None:
    """A Zenoh config file is loaded first: here it alone names the endpoint the node listens on."""
    cfg = tmp_path / "zenoh.json5"
    cfg.write_text('{\n  // comments and trailing commas: JSON5\n  listen: { endpoints: ["%s"], },\n}\n' % endpoint)
    host = Node("host", Deployment(mode="peer", config_file=cfg, listen=[]))
    try:
        out = run_hil("list", "--json", "--wait", "0.5", "--connect", endpoint)
        assert out.returncode == 0, out.stderr
        assert "host" in json.loads(out.stdout)
    finally:
        host.close()


def test_echo_whose_reader_goes_away_ends_quietly(endpoint: str) -> None:
    # `hil echo ... | head -1`: once nothing reads its output, echo has nothing left to do. It used to go on for
    # ever, a traceback per message on stderr (BrokenPipeError in the subscription's handler).
    router = spawn_hil("router", "--listen", endpoint)
    talker = echo = None
    try:
        assert "listening" in router.stdout.readline()
        talker = subprocess.Popen([sys.executable, "-c", PUBLISHER, endpoint], cwd=ROOT)
        echo = spawn_hil("echo", "sim/truth/attitude", "--json", "--connect", endpoint, "--timeout", "60")
        assert json.loads(echo.stdout.readline())["type"] == "truth.attitude"
        echo.stdout.close()
        assert echo.wait(timeout=20) == 0
        err = echo.stderr.read()
        assert "Traceback" not in err and "BrokenPipe" not in err, err
    finally:
        for p in (echo, talker, router):
            if p:
                p.kill()
                p.wait()


def test_a_handler_still_running_as_its_node_closes_loses_only_its_put(endpoint: str) -> None:
    # The vision encoder stopped mid-frame: close() undeclared the publishers while the frame's handler ran on, and
    # its batch's put raised "Undeclared publisher" out of the subscription (a traceback in the node's log). Now
    # that put is lost, counted, and nothing raises.
    talker = Node("talker", Deployment(rendezvous=endpoint))
    node = Node("slow", Deployment(rendezvous=endpoint))
    running, closing = threading.Event(), threading.Event()
    done: list[str] = []

    def slow(msg: m.SunSensor, _key: str) -> None:
        running.set()
        closing.wait(10)
        time.sleep(0.3)  # close() is past its subscribers by now, undeclaring the publishers
        node.publish(node.keys.sun(2), m.SunSensor(t=msg.t, face=2, voltage_mv=1.0))
        done.append("published")

    try:
        node.subscribe(node.keys.sun(1), slow, m.SunSensor)
        node.publisher(node.keys.sun(2))
        deadline = time.monotonic() + 10
        while not running.is_set() and time.monotonic() < deadline:  # until the two have linked up
            with talker.batch():  # the encoder's frames come batched: the handler's put is its batch's flush
                talker.publish(talker.keys.sun(1), m.SunSensor(t=1.0, face=1, voltage_mv=1.0))
            running.wait(0.2)
        assert running.is_set()
        closing.set()
        node.close()
        wait_for(lambda: done)
    finally:
        node.close()
        talker.close()
    assert node.counters["dropped_at_close"] >= 1 and node.counters["callback_errors"] == 0
