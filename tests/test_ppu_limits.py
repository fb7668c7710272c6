"""The PPU and the limits: the I-V curve and eq. 2.2 against hand-computed values, polarity, HV and the arc fault in
the thruster model, the limits file checked at load, the monitor's persistence and overrides, and a red limit on
the PPU current (a simulated arc) aborting a fast-mode run, read back from its MCAP."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from bridge import free_loopback_port
from bridge import messages as m
from bridge.em_model import EMConfig, ThrusterConfig
from bridge.tables import ConfigError
from conftest import run_hil
from rig.config import RigConfig
from rig.truth import TruthSim
from sessions.limits import LimitMonitor, Limits, LimitsError
from sessions.session_file import SessionFile


def test_iv_curve_and_eq_2_2_against_hand_values():
    u = ThrusterConfig()  # flat to 750 V, 60 uA at 1000 V, 200 uA at 1300 V, 380 uA at 1600 V; phi 0.9, 8.68e5 C/kg
    assert u.current_a(700.0) == 0.0 and u.current_a(-700.0) == 0.0
    assert u.current_a(875.0) == pytest.approx(30e-6)               # halfway 750 -> 1000 V: 0 -> 60 uA
    assert u.current_a(-1150.0) == pytest.approx(130e-6)            # either polarity draws the same
    assert u.current_a(1900.0) == pytest.approx(380e-6)             # held beyond the table
    # F = phi I sqrt(2V/(q/m)): 0.9 * 200e-6 * sqrt(2 * 1300 / 8.68e5) = 9.8515e-6 N
    assert u.thrust_n(1300.0, 200e-6) == pytest.approx(0.9 * 200e-6 * math.sqrt(2600.0 / 8.68e5), rel=1e-12)
    assert u.thrust_n(1300.0, 200e-6) == pytest.approx(9.8515e-6, rel=1e-4)
    assert u.thrust_n(-1600.0, 380e-6) == pytest.approx(2.0765e-5, rel=1e-4)  # full thrust, 20.8 uN
    # the PPU interface: the voltage whose eq. 2.2 thrust on the curve is the commanded fraction of 20 uN
    v = u.voltage_for(0.5, 1600.0)
    assert u.thrust_n(v, u.current_a(v)) == pytest.approx(10e-6, rel=1e-9) and 1250.0 < v < 1350.0
    assert u.voltage_for(0.0, 1600.0) == 0.0
    with pytest.raises(ConfigError, match=r"units\[0\]\.iv_current_a.*under max_thrust_N"):
        EMConfig.from_dict({"thrusters": {"units": [{"iv_current_a": [0.0, 0.0, 1e-6, 2e-6, 3e-6]}]}}, "x.toml")
    with pytest.raises(ConfigError, match=r"x.toml: \[em.thrusters.units\[0\].iv_voltage_v\] must start at 0"):
        EMConfig.from_dict({"thrusters": {"units": [{"iv_voltage_v": [0.0, 900.0, 800.0, 1300.0, 1600.0]}]}},
                           "x.toml")


def _ppu_run(cfg: RigConfig, seconds: float, hv_off_at: float | None = None) -> list:
    sim = TruthSim(cfg)
    sim.command_thrusters([0.5, 0.0])
    out = []
    for _ in range(round(seconds / sim.dt)):
        if hv_off_at is not None and abs(sim.t - hv_off_at) < 1e-9:
            sim.command_hv(False)
        tick = sim.step()
        if tick.ppu is not None:
            out.append((tick.t, tick.ppu, tick.thrusters, sim.thrusters.torque))
    return out


def test_polarity_alternates_with_its_transient_and_hv_off_stops_emission():
    cfg = RigConfig.from_dict({"em": {"thrusters": {"reversal_tau_s": 0.05}}, "faults": [
        {"target": "thruster/1", "kind": "arc", "value": 2e-3, "start_s": 3.0, "end_s": 3.5}]})
    rows = _ppu_run(cfg, 6.0, hv_off_at=4.0)
    at = {round(t, 2): (p, th, tq) for t, p, th, tq in rows}
    # reversals at 0.25 s + k s: + before the first, then -, +, -
    assert [at[t][0].polarity[0] for t in (0.2, 0.3, 1.2, 1.3, 2.3)] == [1, -1, -1, 1, -1]
    steady, just_after = at[2.2][0], at[2.3][0]          # 50 ms after the 2.25 s reversal: 1 - e^-1 of |V|
    assert just_after.voltage_v[0] == pytest.approx(-steady.voltage_v[0] * (1 - math.exp(-1.0)), rel=1e-3)
    assert just_after.current_a[0] < steady.current_a[0] and just_after.thrust_est_n[0] < steady.thrust_est_n[0]
    assert steady.thrust_est_n[0] == pytest.approx(10e-6, rel=1e-3)   # eq. 2.2 on the measured V and I: 0.5 x 20 uN
    arc = at[3.2][0]
    assert arc.current_a[1] == pytest.approx(2e-3) and arc.voltage_v[1] == 0.0   # current, no emission
    assert at[3.2][1].thrust_N[1] == 0.0
    off = at[4.5]
    assert off[0].hv_enabled == [False, False] and off[0].polarity == [0, 0]
    assert off[0].voltage_v == [0.0, 0.0] and off[0].current_a == [0.0, 0.0] and off[0].thrust_est_n == [0.0, 0.0]
    assert off[1].actual == (0.0, 0.0) and off[2] == (0.0, 0.0, 0.0)   # no thrust, no torque


def test_limits_file_is_checked_at_load(tmp_path: Path):
    limits = Limits.load()  # the shipped file
    assert {lim.name for lim in limits.limits} >= {"ppu_current", "ppu_voltage"}
    bad = tmp_path / "limits.toml"
    for text, why in (
            ('[[limit]]\nname = "a"\nmessage = "PpuTelemetry"\nfield = "curent_a"\n',
             r"\[limit.a.field\] PpuTelemetry has no field 'curent_a'"),
            ('[[limit]]\nname = "a"\nmessage = "PpuTelemetry"\nfield = "current_a[0]"\nred_high = 1\nyellow_high = 2\n',
             r"\[limit.a\] levels must read"),
            ('[[limit]]\nname = "a"\nmessage = "Gyro"\nfield = "rate_rad_s"\nact = "abort"\n',
             r"\[limit.a\] act = \"abort\" needs a red level"),
            ('[[limit]]\nname = "a"\nmessage = "Gyro"\nfield = "rate_rad_s"\n[override.nulling.a]\nred_high = 1\n',
             r"\[override.nulling\] no such procedure"),
            ('[[limit]]\nname = "a"\nmessage = "Gyro"\nfield = "rate_rad_s"\n[override.rate-nulling.a]\nred = 1\n',
             r"\[override.rate-nulling.a.red\] unknown key")):
        bad.write_text(text)
        with pytest.raises(LimitsError, match=f"{bad}: {why}"):
            Limits.load(bad)


class _Events:
    """The monitor's node, its events kept (the monitor is judged here by calling it as its subscription does)."""

    def __init__(self, node):
        self.node, self.events = node, []
        node.event = lambda severity, kind, text, **data: self.events.append((severity, kind, data))


def test_monitor_persistence_overrides_and_acting_red(make_node):
    limits = Limits.from_dict({
        "limit": [{"name": "i", "message": "PpuTelemetry", "field": "current_a[*]", "yellow_high": 4e-4,
                   "red_high": 1e-3, "persistence": 2, "act": "abort"},
                  {"name": "v0", "message": "PpuTelemetry", "field": "voltage_v[0]", "yellow_high": 1000.0}],
        "override": {"rate-nulling": {"i": {"act": "none"}}}}, "t.toml")
    rec = _Events(make_node("limits"))
    acted: list[str] = []
    mon = LimitMonitor(rec.node, limits, acted.append)
    key = rec.node.keys.ppu()

    def sample(i0: float, i1: float, v0: float = 0.0) -> None:
        mon._on_message(m.PpuTelemetry(t=1.0, voltage_v=[v0, 0.0], current_a=[i0, i1], polarity=[1, 1],
                                       hv_enabled=[True, True], thrust_est_n=[0.0, 0.0]), key)

    sample(5e-4, 0.0, v0=1200.0)       # one yellow sample: not yet (persistence 2); v0 has none
    assert [(s, d["field"], d["level"]) for s, _k, d in rec.events] == [("warning", "voltage_v[0]", "yellow")]
    sample(5e-4, 0.0)                  # the second in a row: current_a[0] yellow; v0 back to normal
    assert {(s, d["field"], d["level"]) for s, _k, d in rec.events[1:]} == {
        ("warning", "current_a[0]", "yellow"), ("info", "voltage_v[0]", "normal")}
    assert next(d for _s, _k, d in rec.events if d["field"] == "current_a[0]")["limit"] == 4e-4 and not acted
    sample(2e-3, 2e-3)
    sample(2e-3, 2e-3)                 # red for two samples: an error event and an abort, entry 0 and 1 alike
    reds = [d for s, _k, d in rec.events if d["level"] == "red"]
    assert [d["field"] for d in reds] == ["current_a[0]", "current_a[1]"] and reds[0]["value"] == 2e-3
    assert len(acted) == 2 and "current_a[0] = 0.002 beyond red high 0.001" in acted[0]
    mon.use_procedure("rate-nulling")   # its override: the same red is recorded and does not act
    sample(0.0, 0.0)
    sample(0.0, 0.0)
    sample(2e-3, 0.0)
    sample(2e-3, 0.0)
    assert rec.events[-1][0] == "error" and len(acted) == 2
    mon.close()


@pytest.mark.timeout(300)
def test_a_simulated_arc_aborts_a_fast_run_on_its_red_limit(tmp_path: Path):
    """A 0.6 mA arc on thruster 1 (yellow: recorded, the run goes on), then a 2 mA arc on thruster 0 (red): the run
    aborts, every thruster goes to 0 and the HV off, all of it in the recording."""
    rig = tmp_path / "arc.toml"
    rig.write_text('[[faults]]\ntarget = "thruster/1"\nkind = "arc"\nvalue = 6.0e-4\nstart_s = 2.0\nend_s = 3.0\n\n'
                   '[[faults]]\ntarget = "thruster/0"\nkind = "arc"\nvalue = 2.0e-3\nstart_s = 5.0\n')
    limits = tmp_path / "limits.toml"  # a lab's own file (`hil run --limits`): yellow at 500 uA, not the shipped 450
    limits.write_text('[[limit]]\nname = "ppu_current"\nmessage = "PpuTelemetry"\nfield = "current_a"\n'
                      'yellow_high = 5.0e-4\nred_high = 1.0e-3\nact = "abort"\n')
    out = tmp_path / "arc.mcap"
    done = run_hil("run", "rate-nulling", "--fast", "--no-camera", "--rig-config", str(rig), "--limits", str(limits),
                   "--out", str(out), "--recordings", str(tmp_path / "rec"),
                   "--rendezvous", f"tcp/127.0.0.1:{free_loopback_port()}", timeout=240)
    assert "verdict: aborted" in done.stdout, done.stdout + done.stderr
    sf = SessionFile.open(out)
    events = [msg for _t, msg in sf.messages({sf.key("session/event")})]
    limit = [e for e in events if e.kind == "limit"]
    yellow = next(e for e in limit if e.data["level"] == "yellow")
    red = next(e for e in limit if e.data["level"] == "red")
    aborted = next(e for e in events if e.kind == "procedure_aborted")
    assert yellow.severity == "warning" and yellow.data["key"] == "actuator/ppu"
    assert yellow.data["field"] == "current_a[1]" and yellow.data["level"] == "yellow"
    assert yellow.data["value"] == pytest.approx(6e-4, abs=1e-6) and yellow.data["limit"] == 5.0e-4
    assert 2.0 <= yellow.t < 3.0 < red.t                  # the yellow did not act: the run went on past it
    assert red.severity == "error" and red.data["field"] == "current_a[0]" and red.data["value"] >= 1e-3
    assert "ppu_current" in aborted.data["reason"] and aborted.t - red.t < 0.5   # within one 2 Hz control cycle
    safe = next(e for e in events if e.kind == "thrusters_safe" and e.t >= red.t)
    assert safe.data["hv_off"] is True
    hv_cmds = [msg for _t, msg in sf.messages({sf.key("actuator/ppu/cmd")})]
    assert hv_cmds and not hv_cmds[0].hv_on and hv_cmds[0].t - red.t < 0.5
    # The EM's reports after the red limit: off from one EM cycle on (its commands take effect then), and off at the
    # end (the run ends once the EM confirms; the testbed's 1 s after the verdict, VERDICT_TAIL_S, keeps them off).
    after = red.t + 0.5 + 1e-6
    cmds = [msg for _t, msg in sf.messages({sf.key("actuator/thrusters/cmd")}) if msg.t > red.t]
    ppu = [msg for _t, msg in sf.messages({sf.key("actuator/ppu")}) if msg.t > red.t]
    sim = [msg for _t, msg in sf.messages({sf.key("sim/actuator/ppu")}) if msg.t >= red.t + 0.05]
    thrusting = lambda c: any(c.levels)  # noqa: E731
    powered = lambda p: any(p.hv_enabled) or any(p.thrust_est_n)  # noqa: E731
    assert cmds and not thrusting(cmds[-1]) and not any(thrusting(c) for c in cmds if c.t >= after)
    assert ppu and not powered(ppu[-1]) and not any(powered(p) for p in ppu if p.t >= after)
    assert sim and all(not any(p.hv_enabled) and not any(p.current_a) for p in sim)


def test_dashboard_limit_board_shows_states_in_colour_and_the_ppu():
    from dashboard.limits import LimitBoard

    board = LimitBoard()
    assert "within limits" in board.html() and "PPU:</b> no telemetry" in board.html()
    for level, value, limit in (("yellow", 6e-4, 4.5e-4), ("red", 2e-3, 1e-3)):
        board.on_event(m.SessionEvent(t=5.0, severity="error", node="session", kind="limit", text="", data={
            "name": "ppu_current", "key": "actuator/ppu", "field": "current_a[0]", "value": value, "limit": limit,
            "level": level}))
    board.on_event(m.SessionEvent(t=5.0, severity="warning", node="session", kind="other", text=""))
    board.on_ppu(m.PpuTelemetry(t=5.0, source="hw", voltage_v=[-1304.4, 0.0], current_a=[2e-3, 0.0],
                                polarity=[-1, 0], hv_enabled=[True, False], thrust_est_n=[1e-5, 0.0]))
    page = board.html()
    assert page.count("current_a[0]") == 1 and 'color:#c92a2a">RED' in page and "0.002" in page
    assert "0: HV - -1304 V 2000 uA 10.0 uN" in page and "1: off 0 0 V 0 uA 0.0 uN" in page
