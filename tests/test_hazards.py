"""Hazardous commands: marked in the dictionaries (bridge/hazards.toml, fsw_link/bridge_map.toml) and checked at
load; `hil` refuses one without --yes (one line, exit 2, nothing on the bus) and sends and logs one with it, who sent
it in the message and in a `hazardous_command` event, both in the recording. (The dashboard's dialog:
test_dashboard_browser.py; its Commander: test_dashboard_commands.py.)"""

from __future__ import annotations

import inspect
import re
from pathlib import Path

import pytest
from mcap.reader import make_reader

from bridge import messages as m
from bridge.em_model import EMConfig
from bridge.hazards import Hazards
from bridge.tables import ConfigError
from conftest import run_hil, spawn_hil, wait_for
from fsw_link.bridge_map import BridgeMap, MapError
from sessions.procedures import PROCEDURES

T = 1.0


def op(action: str, **args) -> m.OperatorCommand:
    return m.OperatorCommand(t=T, action=action, args=args, operator="ana")


def ground(command: str, int_arg: int = 0, level: float = 0.0) -> m.GroundCommand:
    return m.GroundCommand(t=T, t_exec=0.0, command=command, int_arg=int_arg, args=(level, 0.0, 0.0, 0.0))


def fault(target: str, kind: str = "dead") -> m.FaultInjection:
    return m.FaultInjection(t=T, target=target, kind=kind)


HAZARDOUS = [
    (ground("THRUSTLEVEL", 1, 0.25), "thruster fire"),
    (ground("CONTROL", 1), "thruster fire"),
    (op("start_procedure", name="rate-nulling", params={}), "thruster fire"),
    (op("start_procedure", name="sun-tracking"), "thruster fire"),
    (m.PpuCommand(t=T, hv_on=True), "HV on"),
    (op("interlock_override", reason="leak check", duration_s=60.0), "interlock override"),
    (fault("sun/3"), "fault injection on a hardware channel"),
    (fault("gyro/2", "bias"), "fault injection on a hardware channel"),
    (fault("thruster/1", "failed"), "fault injection on a hardware channel"),
    (fault("camera", "blackout"), "fault injection on a hardware channel"),
]
HARMLESS = [ground("THRUSTLEVEL", 1, 0.0), ground("CONTROL", 0), ground("ESTIMATOR", 1), ground("ATT_QUAT", 0, 0.5),
            op("start_procedure", name="ad-static"), op("abort"), op("interlock_override_clear"),
            m.PpuCommand(t=T, hv_on=False), fault("sun/0"), fault("mag", "noise"), fault("thruster/1", "clear"),
            fault("thruster/5", "failed"), m.LampCommand(t=T)]


@pytest.fixture(scope="module")
def hazards() -> Hazards:
    return Hazards.load(extra=BridgeMap.load().hazards)


@pytest.mark.parametrize(("msg", "name"), HAZARDOUS, ids=lambda v: v if isinstance(v, str) else type(v).__name__)
def test_the_hazardous_commands_are_marked(hazards: Hazards, msg: m.Msg, name: str) -> None:
    hazard = hazards.hazard(msg)
    assert hazard is not None and hazard.name == name


@pytest.mark.parametrize("msg", HARMLESS, ids=lambda v: type(v).__name__)
def test_their_harmless_twins_are_not(hazards: Hazards, msg: m.Msg) -> None:
    assert hazards.hazard(msg) is None


def test_hardware_channels_follow_the_em_model() -> None:
    other = Hazards.load(em=EMConfig(fitted_faces=(0, 3)))
    assert other.hazard(fault("sun/0")) is not None and other.hazard(fault("sun/2")) is None


def test_the_procedures_marked_are_the_ones_that_close_the_loop(hazards: Hazards) -> None:
    """Every procedure that turns the control law on (control.close_loop) is marked, and only those."""
    closing = {p.name for p in PROCEDURES.values() if "close_loop(" in inspect.getsource(type(p))}
    marked = {p for p in PROCEDURES if hazards.hazard(op("start_procedure", name=p)) is not None}
    assert closing == marked == {"rate-nulling", "angle-slew", "rate-slew", "sun-tracking"}


@pytest.mark.parametrize(("rule", "problem"), [
    ('message = "Nope"\nwhen = { a = 1 }', "hazard[0].message"),
    ('message = "PpuCommand"\nwhen = { volts = 1 }', "hazard[0].when.volts"),
    ('message = "PpuCommand"\nwhen = { hv_on = { maybe = true } }', "a test is one of"),
    ('message = "GroundCommand"\nwhen = { "args.0" = { gt = "high" } }', "gt compares with a number"),
    ('message = "FaultInjection"\nwhen = { target = { hardware = 1 } }', "hardware takes true or false"),
    ('message = "PpuCommand"\nwhen = {}', "at least one condition"),
])
def test_a_rule_that_does_not_fit_is_refused_at_load(tmp_path: Path, rule: str, problem: str) -> None:
    table = tmp_path / "hazards.toml"
    table.write_text(f'[[hazard]]\nname = "x"\nwhy = "y"\n{rule}\n')
    with pytest.raises(ConfigError, match=re.escape(problem)) as err:
        Hazards.load(table)
    assert str(table) in str(err.value)


def test_a_ground_command_rule_must_name_a_command_of_the_dictionary(tmp_path: Path) -> None:
    text = Path(BridgeMap.load().path).read_text().replace('command = "THRUSTLEVEL"', 'command = "THRUST"')
    (tmp_path / "map.toml").write_text(text)
    with pytest.raises(MapError, match=r"map.toml: \[hazard\[0\]\] .*THRUSTLEVEL, ATT_QUAT"):
        BridgeMap.load(tmp_path / "map.toml")


def test_hil_wants_yes_and_logs_who_sent_it(tmp_path: Path, endpoint: str, make_node) -> None:
    bus = ("--rendezvous", endpoint)
    refused = run_hil("ppu", "hv", "on", *bus)
    assert refused.returncode == 2 and refused.stdout == ""
    assert refused.stderr.count("\n") == 1 and refused.stderr.startswith("hil ppu: HV on: hazardous")
    assert "PpuCommand hv_on=true" in refused.stderr and "add --yes" in refused.stderr
    fire = run_hil("ground", "THRUSTLEVEL", "0", "0.5", *bus)
    assert fire.returncode == 2 and "thruster fire" in fire.stderr and "add --yes" in fire.stderr

    out = tmp_path / "session.mcap"
    recorder = spawn_hil("record", "--out", str(out), "--name", "recorder", *bus)
    watch = make_node("test-watch")
    got: list[m.Msg] = []
    watch.subscribe(watch.keys.all, lambda msg, _k: got.append(msg))
    wait_for(lambda: any(isinstance(x, m.NodeHealth) and x.node == "recorder" for x in got), timeout=60)
    sent = run_hil("ppu", "hv", "on", "--yes", "--operator", "ana", *bus)
    assert sent.returncode == 0, sent.stderr
    assert "sent PpuCommand hv_on=true as ana (HV on, logged)" in sent.stdout
    harmless = run_hil("fault", "sun/0", "dead", "--operator", "ana", *bus)  # simulation only: no --yes
    assert harmless.returncode == 0, harmless.stderr
    wait_for(lambda: any(isinstance(x, m.FaultInjection) for x in got), timeout=10)
    recorder.send_signal(2)
    assert recorder.wait(30) == 0

    with out.open("rb") as f:
        recorded = [m.decode(msg.data) for _s, ch, msg in make_reader(f).iter_messages() if "/foxglove/" not in ch.topic]
    hv = [x for x in recorded if isinstance(x, m.PpuCommand)]
    assert [(x.hv_on, x.operator) for x in hv] == [(True, "ana")]
    logged = [x for x in recorded if isinstance(x, m.SessionEvent) and x.kind == "hazardous_command"]
    assert [(e.data["operator"], e.data["hazard"], e.data["key"]) for e in logged] == [("ana", "HV on",
                                                                                         "actuator/ppu/cmd")]
    assert [x.operator for x in recorded if isinstance(x, m.FaultInjection)] == ["ana"]


def test_a_live_testbed_run_asks_before_it_starts_anything(tmp_path: Path) -> None:
    """`hil up --procedure` without --yes: refused before a node starts or a file is written."""
    from bridge.errors import InputError
    from bridge.testbed import TestbedConfig
    from bridge.testbed_cli import run_testbed

    with pytest.raises(InputError, match=r"thruster fire: hazardous .*angle-slew.*add --yes"):
        run_testbed(TestbedConfig(recordings=tmp_path), None, "angle-slew", {}, None, yes=False)
    assert not any(tmp_path.iterdir())
