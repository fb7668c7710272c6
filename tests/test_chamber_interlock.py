"""The thrust interlock: the authority's verdicts and the operator override (bridge/interlock.py), and its gates
on real parts: the EM link over a python-can virtual bus, the rig's simulated thrusters in fast mode, the session
manager refusing a procedure that needs thrusters."""

from __future__ import annotations

import itertools
import math
import threading

from bridge import messages as m
from bridge.interlock import InterlockAuthority, InterlockConfig, PermitGate, thrust_refusal
from conftest import linked, wait_for
from fsw_link import Dictionary, Link, open_transport
from fsw_link.node import LinkNode
from test_rig_node import _fast_session

_channels = itertools.count()


def p(t: float, pa: float | None, status: str = "ok", source: str = "sim") -> m.ChamberPressure:
    return m.ChamberPressure(t=t, source=source, gauge="g", status=status, pressure_pa=pa)  # type: ignore[arg-type]


def test_the_authority_judges_the_trusted_pressure_and_takes_overrides(make_node):
    node, probe = make_node("route"), make_node("probe")
    events: list[m.SessionEvent] = []
    probe.subscribe(probe.keys.session("event"), lambda e, _k: events.append(e), m.SessionEvent)
    linked(node, node.keys.session("event"))
    auth = InterlockAuthority(node, InterlockConfig(limit_pa=1e-2, fresh_s=1.0), lambda: "hw")
    auth.on_pressure("sim", p(10.0, 1e-4))  # the simulated chamber is not what counts on a rig with a gauge
    assert auth.judge(10.0) == (False, "no chamber pressure from the gauge yet")
    auth.on_pressure("hw", p(10.0, 4e-3))
    assert auth.judge(10.5)[0] and not auth.judge(11.01)[0]  # fresh within 1 s, and not a moment longer
    assert "silent" in auth.judge(11.01)[1]
    auth.on_pressure("hw", p(11.0, 1e-2))
    assert auth.judge(11.0) == (False, "chamber pressure 0.01 Pa at or above the limit 0.01 Pa")
    auth.on_pressure("hw", p(12.0, None, "sensor_error"))
    assert auth.judge(12.0) == (False, "gauge g gives no reading (sensor_error)")
    assert auth.evaluate(12.0).pressure_pa is None

    def operator(action: str, who: str = "ana", **args) -> None:
        auth._on_operator(m.OperatorCommand(t=12.0, action=action, args=args, operator=who), "")

    for bad in ({"who": "", "reason": "x", "duration_s": 10}, {"reason": " ", "duration_s": 10},
                {"reason": "leak check", "duration_s": 0}, {"reason": "leak check", "duration_s": True},
                {"reason": "leak check", "duration_s": 1e9}, {"reason": "leak check"}):
        operator("interlock_override", **bad)
    assert node.counters["interlock_overrides_refused"] == 6 and not auth.judge(12.0)[0]
    real_now = node.now
    node.now = lambda: 12.0  # type: ignore[method-assign]  # the override runs from the node's clock
    try:
        operator("interlock_override", reason="HV conditioning at 5e-2 Pa", duration_s=30)
        permit, why = auth.judge(20.0)
        assert permit and why.startswith("OVERRIDE by ana") and "HV conditioning" in why
        verdict = auth.evaluate(20.0)
        assert verdict.override and verdict.override_by == "ana"
        assert not auth.judge(42.1)[0]  # over after 30 s
        operator("interlock_override", reason="again", duration_s=30)
        operator("interlock_override_clear", who="bo")
        assert not auth.judge(13.0)[0]
    finally:
        node.now = real_now  # type: ignore[method-assign]
    wait_for(lambda: any("cleared by bo" in e.text for e in events))  # the last one said: all are in
    said = [e for e in events if e.kind == "interlock"]
    assert any(e.severity == "critical" and e.data.get("operator") == "ana" and "OVERRIDDEN by ana" in e.text
               for e in said)
    assert any("cleared by bo" in e.text for e in said) and any("refused" in e.text for e in said)


def test_a_gate_is_open_only_on_a_fresh_permit():
    gate = PermitGate(fresh_s=1.0)
    assert "no interlock permit" in gate.closed_because(0.0)
    gate.update(m.Interlock(t=5.0, permit=True, reason="ok", limit_pa=0.01))
    assert gate.open(5.9) and not gate.open(6.01) and "lost" in gate.closed_because(6.01)
    gate.update(m.Interlock(t=4.0, permit=False, reason="older", limit_pa=0.01))  # out of order: ignored
    assert gate.open(5.5)
    gate.update(m.Interlock(t=6.0, permit=False, reason="vented", limit_pa=0.01))
    assert gate.closed_because(6.0) == "interlock closed: vented"
    cmd = lambda name, i=0, level=0.0: m.GroundCommand(t=0, t_exec=0, command=name, int_arg=i, args=(level, 0, 0, 0))
    assert thrust_refusal(cmd("THRUSTLEVEL", 1, 0.3)) and thrust_refusal(cmd("CONTROL", 1))
    assert not thrust_refusal(cmd("THRUSTLEVEL", 1, 0.0)) and not thrust_refusal(cmd("CONTROL", 0))
    assert not thrust_refusal(cmd("ATT_QUAT")) and thrust_refusal(m.PpuCommand(t=0, hv_on=True)) == "HV on"
    assert not thrust_refusal(m.PpuCommand(t=0, hv_on=False))


def test_the_link_sends_no_thrust_without_a_fresh_permit(make_node):
    channel = f"can:virtual:interlock-{next(_channels)}"
    em = Link(open_transport(channel), Dictionary.load())
    link_node = LinkNode(make_node("link"), open_transport(channel), source="sim", fresh_s=1.0)
    pub = make_node("operator")
    stop = threading.Event()
    thread = threading.Thread(target=link_node.run, args=(stop,))
    thread.start()

    def sent(command: str, int_arg: int, permit: bool | None) -> list[int]:
        if permit is not None:
            pub.publish(pub.keys.interlock, m.Interlock(t=pub.now(), permit=permit, reason="test", limit_pa=0.01))
            wait_for(lambda: link_node.gate.last is not None and link_node.gate.last.permit == permit)
        pub.publish(pub.keys.em_cmd, m.GroundCommand(t=pub.now(), t_exec=0.0, command=command, int_arg=int_arg))
        got: list[int] = []
        for _ in range(10):
            got += [r.values["ground_cmd_num"] for r in em.records(timeout=0.1) if r.name == "CMD_GROUND"]
        return got

    try:
        wait_for(lambda: (pub.publish(pub.keys.em_cmd, m.GroundCommand(t=0, t_exec=0, command="ESTIMATOR"))
                          or list(em.records(timeout=0.1))), every=0.1)  # both ways through
        list(em.records(timeout=0.3))
        assert sent("CONTROL", 1, None) == []  # no permit ever heard: closed
        assert sent("CONTROL", 0, None) == [4]  # making the EM safe never waits for a permit
        assert sent("CONTROL", 1, True) == [4]
        assert sent("CONTROL", 1, False) == []
        assert link_node.node.counters["link_commands_interlocked"] == 2
    finally:
        stop.set()
        thread.join(timeout=5)
        link_node.close()
        em.close()


def test_the_rig_holds_its_thrusters_at_zero_without_a_permit(make_node):
    """The fast-mode rig session of test_rig_node, the thruster fired at t = 0.5, but the interlock closed."""
    _, truth, _, events, _ = _fast_session(make_node, "closed", seed=3, permit=False)
    rates = {round(msg.t, 6): msg.w[2] for msg in truth}
    assert abs(rates[1.99] - rates[0.5]) < 1e-6  # only the random-walk wander: no thrust
    wait_for(lambda: any(e.kind == "interlock" and "held at 0" in e.text for e in events))


def test_the_session_manager_refuses_a_thrust_procedure_while_the_interlock_is_closed(make_node):
    from bridge.clock import WallClock
    from sessions.manager import SessionManager

    node, op = make_node("session"), make_node("operator")
    statuses: list[m.ProcedureStatus] = []
    op.subscribe(op.keys.session("procedure"), lambda s, _k: statuses.append(s), m.ProcedureStatus)
    manager = SessionManager(node, WallClock(node), [], echo=lambda _line: None)
    try:
        verdict = m.Interlock(t=op.now(), permit=False, reason="chamber pressure 120 Pa at or above the limit",
                              limit_pa=0.01)
        wait_for(lambda: op.publish(op.keys.interlock, verdict) or manager.gate.last is not None, every=0.1)
        op.publish(op.keys.session("operator"), m.OperatorCommand(
            t=op.now(), action="start_procedure", args={"name": "rate-nulling"}, operator="pytest"))
        wait_for(lambda: statuses)
        assert statuses[-1].state == "aborted" and statuses[-1].step == "interlock"
        assert "refused to start: interlock closed: chamber pressure 120 Pa" in statuses[-1].detail
        assert manager._starts.empty() and node.counters["procedures_refused"] == 1
    finally:
        manager.close()


def test_hv_on_passes_the_rig_only_with_a_permit(make_node):
    from rig.config import RigConfig
    from rig.node import RigNode

    rig = RigNode(make_node("rig"), RigConfig(), seed=1)
    rig.sim.command_hv(False)
    rig._on_hv(m.PpuCommand(t=0.0, hv_on=True, operator="pytest"), "")
    rig._apply_pending(math.inf)
    assert not rig.sim.thrusters.hv_on and rig.node.counters["thrust_interlocked"] == 1  # no permit: refused
    rig.gate.update(m.Interlock(t=0.0, permit=True, reason="test", limit_pa=0.01))
    rig._on_hv(m.PpuCommand(t=0.0, hv_on=True, operator="pytest"), "")
    rig._apply_pending(math.inf)
    assert rig.sim.thrusters.hv_on
