"""The session manager on operator commands: recordings started and stopped, bad requests refused with a reason,
an abort with nothing running still commands the thrusters off, a recorded session replayed on request."""

from __future__ import annotations

import threading

from mcap.reader import make_reader

from bridge import messages as m
from bridge.clock import WallClock
from conftest import wait_for
from sessions.manager import SessionManager


def operator_command(node, action: str, **args) -> None:
    node.publish(node.keys.session("operator"), m.OperatorCommand(t=0.0, action=action, args=args, operator="ci"))


def test_operator_commands(tmp_path, make_node, deployment):
    manager_node, operator = make_node("session"), make_node("operator")
    events: list[m.SessionEvent] = []
    statuses: list[m.ProcedureStatus] = []
    commands: list[m.GroundCommand] = []
    operator.subscribe(operator.keys.session("event"), lambda e, _k: events.append(e), m.SessionEvent)
    operator.subscribe(operator.keys.session("procedure"), lambda s, _k: statuses.append(s), m.ProcedureStatus)
    operator.subscribe(operator.keys.em_cmd, lambda c, _k: commands.append(c), m.GroundCommand)
    clock, stop = WallClock(), threading.Event()
    manager = SessionManager(manager_node, clock, deployment.to_args(), tmp_path)
    loop = threading.Thread(target=manager.loop, args=(stop,))
    loop.start()
    try:
        wait_for(lambda: (operator_command(operator, "no-such-action"), events)[1], timeout=10)  # linked up

        out = tmp_path / "by-operator.mcap"
        operator_command(operator, "start_session", out=str(out), meta={"operator": "bob", "notes": "leak check"})
        wait_for(lambda: any(r.ok for r in operator.session.liveliness().get(
            operator.keys.alive("session-recorder"), timeout=1.0)), timeout=30)
        operator_command(operator, "start_procedure", name="no-such-procedure")
        operator_command(operator, "start_procedure", name="angle-slew", params={"target_deg": "north"})
        wait_for(lambda: statuses, timeout=10)
        assert statuses[-1].state == "aborted" and "target_deg" in statuses[-1].detail
        operator_command(operator, "abort")
        wait_for(lambda: len(commands) >= 3, timeout=10)
        assert [(c.command, c.int_arg, c.args[0]) for c in commands[:3]] == [
            ("CONTROL", 0, 0.0), ("THRUSTLEVEL", 0, 0.0), ("THRUSTLEVEL", 1, 0.0)]
        wait_for(lambda: any(e.kind == "operator_abort" for e in events), timeout=10)
        # No EM answers here, so the abort is said again every second until one would: let two more sets be on
        # the record (the recorder's subscription may come up after its liveliness token).
        wait_for(lambda: len(commands) >= 9, timeout=20)
        operator_command(operator, "stop_session")
        wait_for(lambda: any(e.kind == "session_stopped" for e in events), timeout=40)

        replayed: list[m.GroundCommand] = []
        operator.subscribe(operator.keys.em_cmd, lambda c, _k: c.source == "replay" and replayed.append(c),
                           m.GroundCommand)
        operator_command(operator, "replay", session=str(tmp_path / "missing.mcap"))
        operator_command(operator, "replay", session=str(out), speed=0)
        wait_for(lambda: len(replayed) >= 3, timeout=30)  # the abort's commands again, marked source=replay
        assert [(c.command, c.int_arg) for c in replayed[:3]] == [("CONTROL", 0), ("THRUSTLEVEL", 0), ("THRUSTLEVEL", 1)]
    finally:
        stop.set()
        clock.stop()
        loop.join(timeout=10)
        manager.close()
    kinds = {e.kind for e in events}
    assert {"operator_command_unknown", "procedure_unknown", "procedure_params", "session_started",
            "replay_refused", "replay_started"} <= kinds
    with open(out, "rb") as f:
        reader = make_reader(f)
        md = {r.name: r.metadata for r in reader.iter_metadata()}
        topics = {ch.topic for _s, ch, _m in reader.iter_messages()}
    assert md["session"]["operator"] == "bob" and md["session"]["notes"] == "leak check"
    assert operator.keys.em_cmd in topics  # the abort's thruster commands are on the record


def test_an_abort_heard_before_the_asked_procedure_starts_aborts_it(make_node, deployment, tmp_path):
    """The operator clicks Start then ABORT at once: the abort comes while the start is still queued (here the
    manager's loop is not yet running), and the procedure starts aborted instead of running on."""
    manager_node, operator = make_node("session"), make_node("operator")
    statuses: list[m.ProcedureStatus] = []
    events: list[m.SessionEvent] = []
    operator.subscribe(operator.keys.session("procedure"), lambda s, _k: statuses.append(s), m.ProcedureStatus)
    operator.subscribe(operator.keys.session("event"), lambda e, _k: events.append(e), m.SessionEvent)
    manager = SessionManager(manager_node, WallClock(), deployment.to_args(), tmp_path)
    wait_for(lambda: (operator_command(operator, "no-such-action"), events)[1], timeout=10)  # linked up
    operator_command(operator, "start_procedure", name="ad-static")
    operator_command(operator, "abort")
    wait_for(lambda: any(e.kind == "operator_abort" for e in events), timeout=10)
    stop = threading.Event()
    loop = threading.Thread(target=manager.loop, args=(stop,))
    loop.start()
    try:
        final = wait_for(lambda: [s for s in statuses if s.state in ("passed", "failed", "aborted")], timeout=30)
        assert final[0].procedure == "ad-static" and final[0].verdict == "aborted"
        assert "operator abort by ci" in final[0].detail
        assert not any(s.state == "running" and s.step == "observe" for s in statuses)
    finally:
        stop.set()
        loop.join(timeout=30)
        manager.close()
