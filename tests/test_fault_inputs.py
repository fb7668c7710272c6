"""Fault injection at the inputs: each bad message, command or parameter that crashed a node, put nulls on the bus
or left a thruster firing is reproduced here and now survived, counted, and refused with the reason."""

from __future__ import annotations

import math
import re
import threading
import time

import msgspec
import pytest

from bridge import messages as m
from bridge.clock import WallClock
from bridge.deployment import Deployment
from bridge.em_model import EMConfig
from bridge.testbed import DASHBOARD_TOKEN_ENV, TestbedConfig
from conftest import ROOT, linked, put_raw, wait_for
from rig.config import RigConfig
from rig.node import RigNode
from sessions.manager import SessionManager
from sessions.procedures import PROCEDURES, ParamError
from sessions.runner import ProcedureContext
from bridge.safing import RESEND_S

DEEP = b'{"type":"session.event","t":1,"severity":"info","node":"x","kind":"k","text":"","data":{"a":' \
       + b"[" * 20000 + b"]" * 20000 + b"}}"


def event(t: float = 1.0, **over) -> bytes:
    doc = {"type": "session.event", "t": t, "source": "sim", "severity": "info", "node": "x", "kind": "k", "text": "",
           **over}
    return m._encoder.encode(doc)


# --- one message cannot kill a node ---------------------------------------------------------------------------------


def test_no_single_message_can_kill_a_node(make_node):
    receiver, sender = make_node("receiver"), make_node("sender")
    got: list[m.SessionEvent] = []
    reports: list[m.SessionEvent] = []
    receiver.subscribe("tsat/rig1/probe", lambda e, _k: got.append(e), m.SessionEvent)
    sender.subscribe(sender.keys.session("event"), lambda e, _k: e.kind == "decode_error" and reports.append(e),
                     m.SessionEvent)
    wait_for(lambda: sender.session.put("tsat/rig1/probe", event(0.5)) or got)  # linked up
    bad = [DEEP,                                      # RecursionError before: now a bounded decode
           event(2e10),                               # t in the year 2603 (MCAP's ns stamps overflow)
           event(1.5).replace(b'"t":1.5', b'"t":1e400'),  # an infinity in JSON
           b'{"type":"session.event","t":NaN}',       # NaN is not JSON
           event(2.5) + b" " * m.SessionEvent.max_bytes]  # beyond the type's max_bytes
    before = receiver.counters["decode_errors"]
    for payload in bad + [event(3.0)]:
        put_raw(sender, "tsat/rig1/probe", payload)
    wait_for(lambda: any(e.t == 3.0 for e in got), timeout=30)
    assert receiver.counters["decode_errors"] - before == len(bad)
    assert receiver.counters["callback_errors"] == 0
    wait_for(lambda: reports)  # and it said so (throttled: one a second per key, with the count suppressed)
    assert "undecodable payload on tsat/rig1/probe" in reports[0].text


@pytest.mark.parametrize("msg", [
    m.SunSensor(t=math.nan, face=1, voltage_mv=1.0),
    m.TruthAttitude(t=1.0, q=(0, 0, 0, 1.0), w=(0, 0, math.inf), angle_deg=0.0, rate_deg_s=0.0),
    m.Lamp(t=1.0, position_m=(1.0, 0, 0), on=True, intensity=1e308, azimuth_deg=0.0),
    m.SessionEvent(t=2e10, severity="info", node="x", kind="k", text=""),
    m.SessionEvent(t=1.0, severity="info", node="x", kind="k", text="", data={"level": [0.5, math.nan]}),
], ids=["nan-t", "inf-rate", "1e308-intensity", "t-2e10", "nan-in-data"])
def test_the_encoder_never_emits_null_for_a_number(msg):
    with pytest.raises(m.InvalidMessage):
        m.encode(msg)


def test_an_invalid_message_is_counted_not_published(make_node):
    node, watcher = make_node("model"), make_node("watcher")
    raw: list[bytes] = []
    watcher.subscribe_raw("tsat/rig1/sim/truth/attitude", lambda _k, p: raw.append(p))
    good = m.TruthAttitude(t=1.0, q=(0, 0, 0, 1.0), w=(0, 0, 0), angle_deg=0.0, rate_deg_s=0.0)
    wait_for(lambda: node.publish(node.keys.truth("sim"), good) or raw)  # linked up
    node.publish(node.keys.truth("sim"), m.TruthAttitude(t=1.5, q=(0, 0, 0, 1.0), w=(0, 0, math.nan),
                                                         angle_deg=0.0, rate_deg_s=math.nan))
    node.publish(node.keys.truth("sim"), msgspec.structs.replace(good, t=2.0))
    wait_for(lambda: any(m.decode(p).t == 2.0 for p in raw))  # published after the invalid one, in order
    assert all(b"null" not in p and m.decode(p).t != 1.5 for p in raw)
    assert node.counters["publish_refused"] == 1


# --- commands: the rig --------------------------------------------------------------------------------------------


def test_absurd_lamp_and_fault_commands_are_refused_and_the_rig_runs_on(make_node):
    rig_node, operator = make_node("rig"), make_node("operator")
    rig = RigNode(rig_node, RigConfig(), seed=1, camera=False)
    events: list[m.SessionEvent] = []
    payloads: list[bytes] = []
    operator.subscribe(operator.keys.session("event"), lambda e, _k: events.append(e), m.SessionEvent)
    ours = (operator.keys.lamp_cmd, operator.keys.fault)
    operator.subscribe_raw("tsat/rig1/**", lambda k, p: k not in ours and payloads.append(p))
    stop = threading.Event()
    runner = threading.Thread(target=rig.run, args=(None, stop), daemon=True)
    runner.start()
    try:
        wait_for(lambda: rig.sim.t > 0.2, timeout=20)
        linked(operator, *ours)
        cmd = {"type": "lamp.cmd", "t": time.time(), "source": "sim", "mode": "circle"}
        for change in ({"intensity": 1e308}, {"distance_m": 1e-300}, {"rate_deg_s": 1e308}):
            put_raw(operator, operator.keys.lamp_cmd, m._encoder.encode({**cmd, **change}))
        put_raw(operator, operator.keys.fault, m._encoder.encode(
            {"type": "fault.inject", "t": time.time(), "target": "sun/3", "kind": "noise", "value": 1e308}))
        # Within the message's range, but no fault the rig knows: the rig's own check refuses it, with the reason.
        operator.publish(operator.keys.fault, m.FaultInjection(t=time.time(), target="sun/9", kind="dead"))
        wait_for(lambda: rig_node.counters["decode_errors"] == 4 and rig_node.counters["commands_rejected"] == 1,
                 timeout=20)
        t_before = rig.sim.t
        wait_for(lambda: rig.sim.t > t_before + 0.5, timeout=20)  # still stepping, state not reset
    finally:
        stop.set()
        runner.join(10)
    assert not runner.is_alive() and rig_node.counters["callback_errors"] == 0
    wait_for(lambda: any(e.kind == "command_rejected" and "sun/9" in e.text for e in events))
    assert any(e.kind == "decode_error" and "lamp/cmd" in e.text for e in events)
    for p in payloads:  # nothing the rig published carries a null for a number or fails its own check
        m.decode(p)


def test_the_sun_sensor_model_survives_any_lamp_the_model_allows():
    from rig.truth import TruthSim

    sim = TruthSim(RigConfig(), 1)
    for bad in ({"intensity": 1e308}, {"distance_m": 1e-300}, {"path_rate_deg_s": 1e308}, {"intensity": math.nan}):
        with pytest.raises(ValueError, match="out of range"):
            sim.command_lamp(**bad)
    sim.command_lamp(distance_m=0.1, intensity=1000.0)  # the model's extremes: bright and close
    for _ in range(30):
        tick = sim.observe()
        sim.advance()
        assert all(math.isfinite(v) for r in tick.readings for v in (r.value if isinstance(r.value, tuple)
                                                                     else (r.value,)))


# --- commands: procedures and sessions ----------------------------------------------------------------------------


ABSURD = [  # the eight starts that were accepted and run
    ("ad-static", {"duration_s": "nan"}, "duration_s"),
    ("rate-nulling", {"thrusters": 0}, "thrusters"),
    ("rate-nulling", {"gyro_range_deg_s": "nan"}, "gyro_range_deg_s"),  # no parameter: the EM model's range
    ("angle-slew", {"hold_s": -5}, "hold_s"),
    ("rate-nulling", {"null_timeout_s": "inf"}, "null_timeout_s"),
    ("rate-nulling", {"initial_rate_deg_s": 1e308}, "initial_rate_deg_s"),
    ("rate-slew", {"cmd_period_s": 0}, "cmd_period_s"),
    ("ad-static", {"converge_by_s": 500}, "converge_by_s"),
]


@pytest.mark.parametrize("name, params, culprit", ABSURD)
def test_absurd_procedure_parameters_are_refused_naming_them(name, params, culprit):
    with pytest.raises(ParamError, match=re.escape(culprit)):
        PROCEDURES[name].resolve(params)


def test_every_numeric_parameter_declares_a_range_holding_its_default():
    for proc in PROCEDURES.values():
        for p in proc.all_params():
            if isinstance(p.default, (int, float)) and not isinstance(p.default, bool):
                assert p.limits and p.limits[0] <= p.default <= p.limits[1], (proc.name, p.name)


def test_the_manager_refuses_out_of_range_requests_with_the_reason(make_node, tmp_path):
    node, watcher = make_node("session"), make_node("watcher")
    events: list[m.SessionEvent] = []
    statuses: list[m.ProcedureStatus] = []
    watcher.subscribe(watcher.keys.session("event"), lambda e, _k: events.append(e), m.SessionEvent)
    watcher.subscribe(watcher.keys.session("procedure"), lambda s, _k: statuses.append(s), m.ProcedureStatus)
    manager = SessionManager(node, WallClock(), [], tmp_path)
    existing = tmp_path / "kept.mcap"
    existing.write_bytes(b"recorded")

    def send(action: str, **args) -> None:
        manager._on_operator(m.OperatorCommand(t=1.0, action=action, args=args, operator="ci"), "")

    wait_for(lambda: send("no-such-action") or events)  # linked up
    send("start_procedure", name="rate-nulling", params={"gyro_range_deg_s": "nan"})
    send("start_procedure", name="rate-nulling", params="thrusters=0")
    send("start_session", out=str(existing))             # would have truncated a recording
    send("start_session", out="/etc/passwd.mcap")         # outside the recordings folder
    send("start_session", out="x.mcap", meta={"k": {"deep": [1]}})
    send("replay", session="kept.mcap", speed=math.inf)
    send("replay", session="../../etc/hostname")
    wait_for(lambda: len([e for e in events if e.severity == "error"]) >= 7)
    texts = "\n".join(e.text for e in events)
    for said in ("gyro_range_deg_s", "params must be an object", "never overwritten", "outside the recordings",
                 "meta must be", "replay speed inf", "outside the recordings"):
        assert said in texts
    assert existing.read_bytes() == b"recorded" and manager.recorder is None and manager.replayer is None
    assert node.counters["operator_commands_refused"] == 5 and node.counters["callback_errors"] == 0
    wait_for(lambda: any(s.state == "aborted" and "gyro_range_deg_s" in s.detail for s in statuses))
    manager.safing.close()


# --- aborts -------------------------------------------------------------------------------------------------------


class HoldingEm:
    """A stand-in EM at the FSW's 2 Hz: with the control law off it holds the levels the ground last gave, and it
    reports them on em/telemetry/control. It loses the first THRUSTLEVEL it gets for thruster 1 (a link drop)."""

    def __init__(self, node, levels: list[float]) -> None:
        self.node, self.levels, self.lost = node, list(levels), False
        self.commands: list[m.GroundCommand] = []
        node.subscribe(node.keys.em_cmd, self._on_cmd, m.GroundCommand)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._cycle, daemon=True)
        self._thread.start()

    def _on_cmd(self, cmd: m.GroundCommand, _key: str) -> None:
        self.commands.append(cmd)
        if cmd.command == "THRUSTLEVEL" and 0 <= cmd.int_arg < len(self.levels):
            if cmd.int_arg == 1 and not self.lost:
                self.lost = True
                return
            self.levels[cmd.int_arg] = cmd.args[0]

    def _cycle(self) -> None:
        while not self._stop.wait(0.5):
            self.node.publish(self.node.keys.em_telemetry("control"), m.EmControl(
                t=time.time(), fsw_time=1.0, q_cmd=(0, 0, 0, 1.0), w_cmd=(0, 0, 0), torque_cmd=(0, 0, 0),
                thruster_cmd=list(self.levels)))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)


def test_an_abort_repeats_until_the_em_reads_every_thruster_at_zero(make_node, tmp_path):
    """The reported case: thruster 1 left at 1.0 with the control law off. Here the EM also has a third thruster
    the model does not know and loses the first command to thruster 1: the abort still ends with all three at 0."""
    em = HoldingEm(make_node("em"), [0.0, 1.0, 1.0])
    node, watcher = make_node("session"), make_node("watcher")
    events: list[m.SessionEvent] = []
    watcher.subscribe(watcher.keys.session("event"), lambda e, _k: events.append(e), m.SessionEvent)
    manager = SessionManager(node, WallClock(), [], tmp_path)
    stop = threading.Event()
    loop = threading.Thread(target=manager.loop, args=(stop,), daemon=True)
    loop.start()
    try:
        wait_for(lambda: manager.safing.reported_thrusters == 3, timeout=10)
        manager._on_operator(m.OperatorCommand(t=1.0, action="abort", operator="ci"), "")
        wait_for(lambda: any(e.kind == "thrusters_safe" for e in events), timeout=10 + 4 * RESEND_S)
    finally:
        stop.set()
        manager.clock.stop()
        loop.join(10)
        em.close()
        manager.safing.close()
    assert em.levels == [0.0, 0.0, 0.0] and em.lost
    safe = next(e for e in events if e.kind == "thrusters_safe")
    assert safe.data["sends"] >= 2  # the first set lost thruster 1's command: the abort said it again
    assert {c.int_arg for c in em.commands if c.command == "THRUSTLEVEL"} == {0, 1, 2}
    assert any(c.command == "CONTROL" and c.int_arg == 0 for c in em.commands)


def test_a_nan_limit_cannot_disable_the_over_rate_abort(make_node):
    """The gyro range is the EM model's now, not a parameter; and even a NaN one (a model built past its loader's
    check) aborts on over-rate, because the test is written `not |rate| <= limit`."""
    node = make_node("run")
    proc = PROCEDURES["rate-nulling"]
    with pytest.raises(ParamError, match="unknown parameter 'gyro_range_deg_s'"):
        proc.resolve({"gyro_range_deg_s": "nan"})
    ctx = ProcedureContext(node, WallClock(), proc, proc.resolve({}), em=EMConfig(gyro_range_deg_s=math.nan))
    try:
        ctx._on_truth(m.TruthAttitude(t=1.0, q=(0, 0, 0, 1.0), w=(0, 0, 0.02), angle_deg=0.0, rate_deg_s=1.0), "")
        assert ctx.abort_reason and "beyond the gyro range" in ctx.abort_reason
    finally:
        ctx.close()


# --- exposure -------------------------------------------------------------------------------------------------------


def test_a_zenoh_config_without_listen_endpoints_listens_on_loopback_only(tmp_path):
    quiet = tmp_path / "quiet.json5"
    quiet.write_text('{ mode: "peer", scouting: { multicast: { enabled: false } } }')
    assert Deployment(config_file=quiet).zenoh_config().get_json("listen/endpoints") == '["tcp/127.0.0.1:0"]'
    assert Deployment(mode="router", config_file=quiet).zenoh_config().get_json("listen/endpoints") \
        == '["tcp/127.0.0.1:0"]'
    says = tmp_path / "says.json5"
    says.write_text('{ listen: { endpoints: ["tcp/127.0.0.1:7999"] } }')
    assert Deployment(config_file=says).zenoh_config().get_json("listen/endpoints") == '["tcp/127.0.0.1:7999"]'


def test_the_example_testbed_config_names_only_files_that_exist():
    example = ROOT / "bridge" / "testbed.example.toml"
    named = re.findall(r'config\s*=\s*"([^"]+\.json5)"', example.read_text())
    assert named
    for name in named:
        Deployment(config_file=example.parent / name).zenoh_config()  # exists and Zenoh reads it


def test_the_dashboard_token_goes_to_its_child_by_environment_not_argv():
    cfg = TestbedConfig(dashboard_token="s3cret-token")
    spec = next(s for s in cfg.specs() if s.name == "dashboard")
    assert "s3cret-token" not in " ".join(spec.argv) and spec.env == {DASHBOARD_TOKEN_ENV: "s3cret-token"}


def test_a_node_beats_at_once(make_node):
    watcher = make_node("watcher")
    beats: list[m.NodeHealth] = []
    watcher.subscribe(watcher.keys.health("slow"), lambda h, _k: beats.append(h), m.NodeHealth)
    time.sleep(0.3)
    started = time.monotonic()
    make_node("slow", session=watcher.session, heartbeat_s=60.0)  # one session: no link to wait for
    wait_for(lambda: beats, timeout=10)
    assert time.monotonic() - started < 10  # not after its 60 s period
    assert beats[0].uptime_s < 2.0
