"""Guards where time and testbeds meet: samples of another clock or another testbed instance are refused, counted
and reported; a procedure refuses an absurd initial angle; routing ignores jitter but not a dropout; a testbed's
nodes die with its supervisor, SIGKILL included, and a second testbed on the same rendezvous is refused."""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from bridge import Deployment, Node
from bridge import messages as m
from bridge.routing import Router, RoutingConfig
from bridge.supervisor import NodeSpec, Supervisor
from conftest import linked, run_hil, spawn_hil, wait_for
from test_bridge_routing import StampClock
from sessions.procedures import PROCEDURES
from sessions.procedures.base import plausible_angle


def _gyro(t: float) -> m.Gyro:
    return m.Gyro(t=t, face=2, rate_rad_s=0.0)


def _hear(taker: Node, witness: Node, *senders: Node) -> tuple[list[m.Gyro], list[m.SessionEvent]]:
    """The gyro/2 samples `taker` accepts and the events `witness` hears, once both subscriptions have reached
    the `senders` and the taker (each refusal's event goes out once)."""
    got: list[m.Gyro] = []
    events: list[m.SessionEvent] = []
    taker.subscribe(taker.keys.gyro(2), lambda x, _k: got.append(x), m.Gyro)
    witness.subscribe(witness.keys.session("event"), lambda x, _k: events.append(x), m.SessionEvent)
    for sender in senders:
        linked(sender, sender.keys.gyro(2))
    linked(taker, taker.keys.session("event"))
    return got, events


def test_stale_and_future_samples_refused_and_counted(endpoint: str) -> None:
    dep = Deployment(rendezvous=endpoint, instance="tb1")
    src, dst, probe = Node("src", dep), Node("dst", dep), Node("probe", dep, max_skew_s=None)
    try:
        got, events = _hear(dst, probe, src)
        now = time.time()
        for t in (now, now - 5.0, now + 5.0, now + 0.5):
            src.publish(src.keys.gyro(2), _gyro(t))
        wait_for(lambda: dst.counters["future_refused"] and dst.counters["stale_refused"] and len(got) == 2)
        assert [x.t for x in got] == [now, now + 0.5]  # within the default 1 s: accepted
        assert (dst.counters["stale_refused"], dst.counters["future_refused"]) == (1, 1)
        wait_for(lambda: {"stale_refused", "future_refused"} <= {e.kind for e in events if e.node == "dst"})
    finally:
        for n in (src, dst, probe):
            n.close()


def test_messages_of_another_instance_refused_and_reported(endpoint: str) -> None:
    mine, stray = Deployment(rendezvous=endpoint, instance="mine"), Deployment(rendezvous=endpoint, instance="dead")
    node, other, tool = Node("route", mine), Node("rig", stray), Node("fault", Deployment(rendezvous=endpoint))
    try:
        got, events = _hear(node, node, other, tool)
        other.publish(other.keys.gyro(2), _gyro(time.time()))
        tool.publish(tool.keys.gyro(2), m.Gyro(t=time.time(), source="hw", face=2, rate_rad_s=0.0))
        wait_for(lambda: node.counters["foreign_refused"] == 1 and got)
        time.sleep(0.2)
        # the standalone tool (no instance) is heard, the dead testbed's node is not
        assert [x.source for x in got] == ["hw"]
        wait_for(lambda: any(e.kind == "foreign_refused" and "dead" in e.text for e in events))
    finally:
        for n in (node, other, tool):
            n.close()


def test_liveliness_tokens_of_another_instance_refused_and_reported(endpoint: str) -> None:
    """A token carries its testbed instance: a node of another one is refused and reported, and a stray of the same
    name leaving does not make the fast clock stop waiting for this testbed's own participant."""
    from bridge.clock import SimClockMaster

    mine, stray = Deployment(rendezvous=endpoint, instance="mine"), Deployment(rendezvous=endpoint, instance="dead")
    rig = Node("rig", mine)
    em = Node("em", mine)
    events: list[m.SessionEvent] = []
    rig.subscribe(rig.keys.session("event"), lambda x, _k: events.append(x), m.SessionEvent)
    master = SimClockMaster(rig, participants=("em",))
    seen: list[tuple[str, bool]] = []
    rig.watch_peers(lambda name, up: seen.append((name, up)))
    try:
        wait_for(lambda: ("em", True) in seen)
        ghost = Node("em", stray)  # an orphan of a dead testbed, same name
        wait_for(lambda: any(e.kind == "foreign_refused" and "dead" in e.text and e.data.get("node_name") == "em"
                             for e in events))
        assert rig.counters["foreign_refused"] >= 1
        ghost.close()
        time.sleep(1.0)
        assert "em" in master._expected and not any(e.kind == "clock_participant_lost" for e in events)
        assert seen.count(("em", True)) == 1 and ("em", False) not in seen
        em.close()  # this testbed's own em leaving is seen
        wait_for(lambda: ("em", False) in seen and "em" not in master._expected)
    finally:
        master.stop()
        for n in (rig, em):
            n.close()


class _Ctx:
    """Just enough of a ProcedureContext for the common opening (sessions.procedures.base.prepare)."""

    def __init__(self, angle_deg: float) -> None:
        self.angle_deg, self.rate_deg_s = angle_deg, 0.0
        self.truth = self.attitude = object()
        self.checks: list[tuple[str, bool, str]] = []

    def step(self, *_a) -> None: ...
    def thrusters_off(self, why: str = "", abort: bool = True) -> None: ...
    def wait_for(self, pred, _timeout, _what) -> bool: return pred()
    def check(self, name: str, ok: bool, detail: str) -> None: self.checks.append((name, ok, detail))
    def abort(self, reason: str) -> None: raise RuntimeError(reason)


@pytest.mark.parametrize("angle, ok", [(720.2, True), (253_751_760.0, False), (float("nan"), False)])
def test_initial_condition_judges_wrapped_and_refuses_absurd_angles(angle: float, ok: bool) -> None:
    proc = PROCEDURES["ad-static"]
    ctx = _Ctx(angle)
    if ok:
        proc.prepare(ctx, proc.resolve({}))
    else:
        with pytest.raises(RuntimeError, match="initial condition"):
            proc.prepare(ctx, proc.resolve({}))
    (name, passed, detail), = ctx.checks
    assert passed is ok and plausible_angle(angle) is ok
    assert ("at 0.2 deg" in detail) if ok else ("absurd" in detail)


def test_routing_ignores_jitter_and_switches_on_a_dropout(make_node) -> None:
    """Hardware samples arriving late (up to 0.25 s behind the simulated stream, in any order) never flip the
    channel; a real dropout does within the EM's 0.5 s cycle; the way back needs recover_s of healthy hardware."""
    node = make_node("route")
    node.attach_clock(clock := StampClock())  # real time: the router's clock runs with the simulated stream
    router = Router(node, RoutingConfig(modes={"sun/3": "auto"}, stale_s=0.3, recover_s=1.0))
    route = router.routes["sun/3"]
    hw = lambda t: m.SunSensor(t=t, source="hw", face=3, voltage_mv=41.0)  # noqa: E731
    sim = lambda t: m.SunSensor(t=t, source="sim", face=3, voltage_mv=40.0)  # noqa: E731
    late: list[float] = []
    for k in range(400):  # 4 s at 100 Hz; hardware delivered in bursts, up to 25 steps late
        clock.t = t = round(k * 0.01, 6)
        late.append(t)
        router.on_sample("sun/3", "sim", sim(t))
        if k % 25 == 24:
            for tl in reversed(late):
                router.on_sample("sun/3", "hw", hw(tl))
            late.clear()
    assert route.selected == "hw" and route.switches == 1  # once, after 1 s healthy; never back on the jitter
    for k in range(400, 460):  # the hardware goes silent at t = 4.0
        clock.t = round(k * 0.01, 6)
        router.on_sample("sun/3", "sim", sim(clock.t))
        if route.selected == "sim":
            break
    assert route.selected == "sim" and k * 0.01 - 3.99 <= 0.5


def _children(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"
    except FileNotFoundError:
        return False


def test_second_testbed_refused_and_nodes_die_with_a_killed_supervisor(tmp_path, endpoint: str) -> None:
    sup = spawn_hil("demo", "--no-dashboard", "--rendezvous", endpoint, "--recordings", str(tmp_path))
    said: list[str] = []
    threading.Thread(target=lambda: said.extend(sup.stderr), daemon=True).start()
    try:
        listing = lambda: run_hil("list", "--json", "--wait", "0.5", "--rendezvous", endpoint).stdout  # noqa: E731
        wait_for(lambda: all(f'"{n}"' in listing() for n in ("rig", "em", "route", "record")), timeout=120,
                 every=1.0)
        second = run_hil("demo", "--no-dashboard", "--rendezvous", endpoint, "--recordings", str(tmp_path / "b"))
        assert second.returncode == 2 and "taken" in second.stderr
        stray = Node("rig", Deployment(rendezvous=endpoint, instance="leftover"))
        try:  # a node of another (dead) testbed heartbeats on this bus: the supervisor refuses and reports it
            wait_for(lambda: any("another testbed instance" in line for line in said), timeout=30)
        finally:
            stray.close()
        nodes = _children(sup.pid)
        assert len(nodes) >= 5
        os.kill(sup.pid, signal.SIGKILL)
        sup.wait()
        end = time.monotonic() + 2.0
        while time.monotonic() < end and any(_alive(p) for p in nodes):
            time.sleep(0.05)
        assert not [p for p in nodes if _alive(p)]
    finally:
        for p in _children(sup.pid) if sup.poll() is None else []:
            os.kill(p, signal.SIGKILL)
        sup.kill()
        sup.wait()


def test_a_sigterm_any_thread_takes_stops_the_node_at_once(endpoint: str) -> None:
    """The kernel may hand a node's SIGTERM to any of its threads (one of Zenoh's), while Python runs the handler
    only in the main thread: the node still stops cleanly at once, not when the supervisor's SIGKILL comes."""
    router = spawn_hil("router", "--listen", endpoint)
    assert "listening" in router.stdout.readline(), router.stderr.read()
    others = sorted(int(t) for t in os.listdir(f"/proc/{router.pid}/task") if int(t) != router.pid)
    assert others, "a node has threads besides its main one"
    assert ctypes.CDLL(None, use_errno=True).tgkill(router.pid, others[-1], signal.SIGTERM) == 0
    try:
        assert router.wait(5) == 0
    except subprocess.TimeoutExpired:
        raise AssertionError("a SIGTERM taken by another thread than the main one left the node running") from None
    assert "signal SIGTERM: stopping" in router.stderr.read()


def test_a_node_that_ignores_sigterm_is_killed_and_reported(make_node, tmp_path, monkeypatch) -> None:
    """The staged stop SIGKILLs a node still running after its stop timeout, and says so: counted, and an error
    event on the bus (so a recording that ends without the node's clean close shows why)."""
    events: list[m.SessionEvent] = []
    watch = make_node("watch")
    watch.subscribe(watch.keys.session("event"), lambda e, _k: events.append(e), m.SessionEvent)
    sup = Supervisor(make_node("supervisor"), tmp_path)
    stubborn = "import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); print('up', flush=True); " \
               "time.sleep(60)"
    monkeypatch.setattr(sup, "argv", lambda spec: [sys.executable, "-c", stubborn])
    sup.add(NodeSpec("stubborn", [], restart=False, stop_timeout_s=0.5))
    sup.start()
    wait_for(lambda: "up" in (tmp_path / "stubborn.log").read_text())
    t0 = time.monotonic()
    sup.stop()
    assert time.monotonic() - t0 < 5
    assert sup.node.counters["nodes_killed_at_stop"] == 1
    wait_for(lambda: any(e.kind == "node_killed" and e.data["node_name"] == "stubborn" for e in events))
