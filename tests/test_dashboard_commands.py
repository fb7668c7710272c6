"""What the dashboard's commands put on the bus: the right message on the right key, stamped with testbed time,
and one log event each naming who sent it."""

from __future__ import annotations

from bridge import messages as m
from dashboard.access import Access, Commander
from tests.conftest import wait_for


def test_commands_carry_testbed_time_and_are_logged(make_node):
    dash, watch = make_node("dashboard"), make_node("test-watch")
    got: list[tuple[str, m.Msg]] = []
    watch.subscribe(watch.keys.all, lambda msg, key: got.append((watch.keys.relative(key), msg)))
    cmd = Commander(dash, Access("127.0.0.1", None), now=lambda: 42.0)   # a fast-mode run at t = 42 s
    # The dashboard's heartbeat has reached the watcher: its subscription is in place, nothing sent is missed.
    wait_for(lambda: any(isinstance(msg, m.NodeHealth) and msg.node == "dashboard" for _k, msg in got))

    assert cmd.source(3, "ana", "sun/3", "hw")
    # A fault on a real thruster and a procedure that fires the thrusters are hazardous: held until confirmed.
    asked = cmd.fault(3, "ana", "thruster/1", "weak", 0.5, 10.0)
    assert not asked and asked.hazard.name == "fault injection on a hardware channel"
    assert asked.command.startswith('FaultInjection target="thruster/1", kind="weak", value=0.5')
    assert asked.confirm()
    assert cmd.lamp(3, "ana", m.LampCommand(t=0.0, mode="circle", rate_deg_s=0.2))
    asked = cmd.operator_command(3, "ana", "start_procedure", {"name": "rate-slew", "params": {"rate_deg_s": 1}})
    assert not asked and asked.hazard.name == "thruster fire" and 'args={"name":"rate-slew"' in asked.command
    assert asked.confirm()
    assert not cmd.hv(3, "ana", True).sent  # held, never confirmed: nothing is sent
    assert cmd.hv(3, "ana", False)          # HV off is not hazardous
    wait_for(lambda: sum(isinstance(msg, m.SessionEvent) and msg.kind == "operator_command" for _k, msg in got) == 5)
    wait_for(lambda: sum(isinstance(msg, m.SessionEvent) and msg.kind == "hazardous_command" for _k, msg in got) == 2)

    by_key = {k: msg for k, msg in got if not isinstance(msg, (m.SessionEvent, m.NodeHealth))}
    sel = by_key["routing/set/sun/3"]
    assert isinstance(sel, m.SourceSelection) and sel.channel == "sun/3" and sel.mode == "hw"
    fault = by_key["fault"]
    assert (fault.target, fault.kind, fault.value, fault.t_start, fault.t_end) == ("thruster/1", "weak", 0.5, 42.0, 52.0)
    lamp = by_key["lamp/cmd"]
    assert lamp.t == 42.0 and lamp.mode == "circle" and lamp.rate_deg_s == 0.2
    op = by_key["session/operator"]
    assert op.t == 42.0 and op.operator == "ana (client 3)" and op.args["params"] == {"rate_deg_s": 1}
    logged = [msg for _k, msg in got if isinstance(msg, m.SessionEvent)]
    assert {e.data["operator"] for e in logged} == {"ana (client 3)"}
    assert {e.data["key"] for e in logged} == {"routing/set/sun/3", "fault", "lamp/cmd", "session/operator",
                                               "actuator/ppu/cmd"}
    assert [msg.hv_on for _k, msg in got if isinstance(msg, m.PpuCommand)] == [False]
    hazardous = {e.data["hazard"]: e for e in logged if e.kind == "hazardous_command"}
    assert hazardous.keys() == {"fault injection on a hardware channel", "thruster fire"}
    assert hazardous["thruster fire"].data["message"]["args"]["name"] == "rate-slew"
    assert fault.operator == "ana (client 3)"

    assert cmd.fault(3, "ana", "camera", "clear", 0.0, 0.0)
    wait_for(lambda: any(isinstance(msg, m.FaultInjection) and msg.kind == "clear" for _k, msg in got))
    clear = next(msg for _k, msg in got if isinstance(msg, m.FaultInjection) and msg.kind == "clear")
    assert clear.t_end is None   # no duration: until cleared
