"""A rate-nulling run in fast mode on the whole simulated testbed (`hil run`) while the simulated chamber vents
halfway: the interlock closes, the run aborts within one control cycle, every later thruster command is 0, and the
reason is in the recording (read back from the MCAP) and on the dashboard's glance (fed what was recorded)."""

from __future__ import annotations

import math

import pytest
from mcap.reader import make_reader

from bridge import messages as m
from bridge.keys import Keys
from conftest import run_hil
from dashboard.glance import RED, Glance
from dashboard.plots import plot_specs, uplot_options, window_data
from dashboard.status import Status
from dashboard.telemetry import Telemetry
from rig.em.fswparam import load_fswparam

pytestmark = pytest.mark.timeout(240)
VENT_S = 10.0  # the EM is still braking then (1 deg/s takes about 40 s to null)
LIMIT_PA = 1.0e-2


def test_a_vent_halfway_aborts_the_run_within_one_cycle(tmp_path, endpoint):
    vent = tmp_path / "vent.toml"
    vent.write_text(f'[[faults]]\ntarget = "chamber"\nkind = "vent"\nstart_s = {VENT_S}\n')
    out = tmp_path / "vent.mcap"
    params = ["initial_rate_deg_s=1.0", "null_timeout_s=20", "settle_timeout_s=10", "hold_s=5"]
    # the listing's allocation faults on the x/y torque and never fires on the rig: the fix lets it brake
    done = run_hil("run", "rate-nulling", "--fast", "--no-camera", "--rig-config", str(vent), "--fixes",
                   "testbed_mask_torque", *[a for kv in params for a in ("--param", kv)], "--out", str(out),
                   "--recordings", str(tmp_path), "--rendezvous", endpoint, timeout=200)
    assert done.returncode == 1, done.stdout + done.stderr  # aborted
    assert "interlock closed" in done.stdout

    keys = Keys()
    topics = {keys.thruster_cmd: [], keys.thrusters: [], keys.session("event"): [], keys.session("procedure"): [],
              keys.pressure("sim"): [], keys.pressure(): [], keys.interlock: []}
    with open(out, "rb") as fh:
        for _s, channel, msg in make_reader(fh).iter_messages(topics=list(topics)):
            topics[channel.topic].append(m.decode(msg.data))
    cmds, states, events = topics[keys.thruster_cmd], topics[keys.thrusters], topics[keys.session("event")]

    crossed = next(p for p in topics[keys.pressure("sim")] if p.pressure_pa is not None and p.pressure_pa >= LIMIT_PA)
    assert VENT_S <= crossed.t <= VENT_S + 0.11  # the vent fills the chamber past the limit within one gauge sample
    closed = next(i for i in topics[keys.interlock] if not i.permit)
    assert closed.t == pytest.approx(crossed.t) and "at or above the limit" in closed.reason
    aborted = next(e for e in events if e.kind == "procedure_aborted")
    assert "interlock closed: chamber pressure" in aborted.text and aborted.severity == "critical"
    cycle = load_fswparam().cyc_period
    assert aborted.t - crossed.t <= cycle  # within one control cycle of the pressure rise
    print(f"pressure crossed {LIMIT_PA:g} Pa at t = {crossed.t:.2f} s; aborted {aborted.t - crossed.t:.3f} s later")
    assert any(any(c.levels) for c in cmds if c.t < crossed.t)  # it was firing before
    after = [c for c in cmds if c.t > aborted.t + cycle + 1e-6]
    assert after and all(not any(c.levels) for c in after)  # every later thruster command 0
    held = [s for s in states if s.t > crossed.t + 0.1]  # the rig's own gate, from the first state after the rise
    assert held and all(not any(s.commanded) for s in held)
    assert all(max(s.actual) < 1e-3 for s in held if s.t > crossed.t + 2.0)  # the PPU's decay (tau ~0.2 s), then off
    assert any(e.kind == "interlock" and e.node == "rig" and "held at 0" in e.text for e in events)
    final = [s for s in topics[keys.session("procedure")] if s.state == "aborted"][-1]
    assert final.verdict == "aborted" and "interlock closed: chamber pressure" in final.detail

    # The dashboard's glance, fed what was recorded: the run aborted, the interlock closed, with the reason.
    status = Status(10)
    glance = Glance(status, att_tol_deg=2.0, rate_tol_deg_s=0.05)
    status.on_procedure(final)
    for msg in (topics[keys.pressure()][-1], topics[keys.interlock][-1]):
        glance.on_chamber(msg)
    t_end = topics[keys.interlock][-1].t
    html = glance.html(None, t_end, None)
    row = glance.chamber_row(t_end)
    assert "aborted" in glance.procedure_row() and f"solid {RED}" in row and "CLOSED" in row
    assert "at or above the limit" in row and "Pa" in row and 'data-glance="chamber"' in html
    assert math.isfinite(t_end)

    # ... and its pressure plot: log scale, the vent's rise over four decades, the limit beside it.
    tm = Telemetry(history_s=120.0)
    for msg in topics[keys.pressure()]:
        tm.on_pressure(msg)
    for msg in topics[keys.interlock][-1:]:
        tm.on_interlock(msg)
    specs = plot_specs(2)
    spec = next(sp for sp in specs if sp.log_y)
    assert uplot_options(spec, 60.0)["scales"]["y"]["distr"] == 3
    x, pressure, limit = window_data(tm, specs, 60.0, 600)[specs.index(spec)]
    assert pressure.min() < 1e-3 and pressure.max() > 10.0 and set(limit) == {LIMIT_PA}
