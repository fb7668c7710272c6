"""Each of the six procedures runs to a verdict in fast mode on the simulated testbed, and an aborted run records
why and leaves every thruster commanded off.

The testbed here is assembled from the real nodes: the rig (clock master), the source router and the recorder as
`hil` child processes; the virtual EM, its link on a python-can virtual bus and the session manager in this process
(the EM and its link must share a process to share a virtual bus). Durations are cut short with parameters.
"""

from __future__ import annotations

import json
import subprocess
import threading
import time
import uuid
from contextlib import contextmanager
from pathlib import Path

import pytest
from mcap.reader import make_reader

import fsw_link
from bridge import messages as m
from bridge.clock import clock_factory
from bridge.node import Node
from bridge.testbed import TestbedConfig
from conftest import ROOT, hil_argv, wait_for
from rig.config import RigConfig
from rig.em.computer import EmComputer
from rig.em.fswparam import load_fswparam
from rig.em.node import run_em
from sessions.embedded import write_setup
from sessions.manager import SessionManager
from sessions.procedures import PROCEDURES
from test_sessions_recorder import NODE, check_with_mcap_core

pytestmark = pytest.mark.timeout(180)
FINAL = ("passed", "failed", "aborted")


@contextmanager
def sim_testbed(tmp_path: Path, deployment, procedure: str, params: dict, seed: int = 1, fixes: tuple = ()):
    """The simulated testbed in `procedure`'s initial condition; yields (operator node, statuses, session file).
    `fixes`: the virtual EM's departures from the listing (rig/em/README.md)."""
    rig_toml, em_args = write_setup(PROCEDURES[procedure], params, tmp_path, seed, fixes=fixes)
    out = tmp_path / f"{procedure}.mcap"
    bus = deployment.to_args()

    def hil(name: str, *args: str) -> subprocess.Popen:  # output to a log file: a full pipe would stall lockstep
        with open(tmp_path / f"{name}.log", "wb") as log:
            return subprocess.Popen(hil_argv(*args, *bus), stdout=log, stderr=subprocess.STDOUT, cwd=ROOT)

    procs = [hil("record", "record", "--out", str(out), "--name", "record")]
    nodes: list[Node] = []
    stop = threading.Event()
    threads: list[threading.Thread] = []
    links: list = []  # the EM's and the link node's ends of the virtual bus, shut down at the end
    try:
        operator = Node("operator", deployment)
        nodes.append(operator)
        statuses: list[m.ProcedureStatus] = []
        operator.subscribe(operator.keys.session("procedure"), lambda s, _k: statuses.append(s), m.ProcedureStatus)
        wait_for(lambda: any(r.ok for r in operator.session.liveliness().get(operator.keys.alive("record"),
                                                                              timeout=1.0)), timeout=30)
        procs.append(hil("route", "route", "--fast", *TestbedConfig().routing_args()))

        channel = f"can:virtual:tsat-{uuid.uuid4().hex[:8]}"
        # Every node constructed with its clock, and started once its subscriptions are in (bridge/node.py)
        em_node = Node("em", deployment, clock=clock_factory(True))
        link_node = Node("link", deployment, clock=clock_factory(True, participant=False))
        session_node = Node("session", deployment, clock=clock_factory(True))
        nodes += [em_node, link_node, session_node]
        em_clock, session_clock = em_node.clock, session_node.clock
        em_link = fsw_link.Link(fsw_link.open_transport(channel), clock=em_clock.now)
        link = fsw_link.LinkNode(link_node, fsw_link.open_transport(channel), source="sim")
        links += [em_link, link]
        link_node.start()
        computer = EmComputer(load_fswparam(em_args[1]), RigConfig.load(rig_toml).em)
        manager = SessionManager(session_node, session_clock, bus, echo=print)
        session_node.start()
        threads = [threading.Thread(target=run_em, args=(computer, em_node, em_link, em_clock, stop)),
                   threading.Thread(target=link.run, args=(stop,)),
                   threading.Thread(target=manager.loop, args=(stop,))]
        for th in threads:
            th.start()
        procs.append(hil("rig", "rig", "run", "--fast", "--seed", str(seed), "--config", str(rig_toml),
                         "--participants", "em,session", "--no-camera",
                         # The clock waits for the forwarders too: a router still starting (a loaded machine) must
                         # not let testbed time run on without it, or a procedure's connect step times out in it.
                         "--members", "route,link"))
        yield operator, statuses, out
    finally:
        stop.set()
        for clock in (em_clock, session_clock):
            clock.stop()
        for th in threads:
            th.join(timeout=10)
        for end in links:
            end.close()
        for n in reversed(nodes):
            n.close()
        for p in reversed(procs):  # rig, router, then the recorder, once what was in flight has landed
            if p is procs[0]:
                time.sleep(0.5)
            p.terminate()  # SIGTERM: a clean stop, the recording closed
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()


def start(operator: Node, statuses: list[m.ProcedureStatus], name: str, params: dict) -> None:
    """Ask the session manager to run `name`; ask again while nothing was heard (a message published before the
    peers have linked up is lost; the manager refuses a second start while one is queued or running)."""
    for _ in range(10):
        operator.publish(operator.keys.session("operator"), m.OperatorCommand(
            t=0.0, action="start_procedure", args={"name": name, "params": params}, operator="pytest"))
        try:
            wait_for(lambda: statuses, timeout=3)
            return
        except AssertionError:
            continue
    raise AssertionError("the session manager never answered")


def final(statuses: list[m.ProcedureStatus]) -> m.ProcedureStatus | None:
    return next((s for s in reversed(statuses) if s.state in FINAL), None)


# A verdict, not a pass, is asked for: without the port's fixes the listing's allocation faults on the x/y torque
# and never fires, so the driven procedures end on their timeouts, and short ones run every step just the same.
SHORT = {
    "ad-static": {"duration_s": 10, "converge_by_s": 8},
    "ad-rotating": {"duration_s": 10, "converge_by_s": 8},
    "rate-nulling": {"initial_rate_deg_s": 0.3, "null_timeout_s": 8, "settle_timeout_s": 4, "hold_s": 3},
    "angle-slew": {"target_deg": 3, "settle_timeout_s": 8, "hold_s": 3},
    "rate-slew": {"rate_deg_s": 0.1, "spinup_timeout_s": 6, "hold_s": 3},
    "sun-tracking": {"lamp_rate_deg_s": 0.1, "acquire_timeout_s": 10, "track_s": 5},
}


@pytest.mark.parametrize("name", list(SHORT))
def test_procedure_runs_to_a_verdict_in_fast_mode(tmp_path, deployment, name):
    with sim_testbed(tmp_path, deployment, name, SHORT[name]) as (operator, statuses, out):
        start(operator, statuses, name, SHORT[name])
        wait_for(lambda: final(statuses), timeout=150)
    f = final(statuses)
    assert f.procedure == name and f.verdict in ("pass", "fail"), f
    steps = [s.step for s in statuses]
    assert {"connect", "safe", "initial condition"} <= set(steps)
    with open(out, "rb") as fh:
        md = {r.name: r.metadata for r in make_reader(fh).iter_metadata()}
    assert md["procedure"]["name"] == name and md["procedure"]["verdict"] == f.verdict
    if name == "ad-static" and NODE:  # a real run's recording, read back by Foxglove's own reader
        said = json.loads((tmp_path / "record.log").read_text().strip().splitlines()[-1])
        idx = check_with_mcap_core(out)["indexed"]
        assert idx["messageCount"] == said["written"] and idx["countsByTopic"] == said["by_topic"]
        assert said["dropped"] == 0 and all(ch["schemaName"] for ch in idx["channels"])
        assert {"tsat.TruthAttitude", "tsat.EmAttitude", "foxglove.FrameTransform"} <= {
            ch["schemaName"] for ch in idx["channels"]}


def test_operator_abort_stops_the_thrusters_within_one_cycle(tmp_path, deployment):
    params = {"initial_rate_deg_s": 1.0, "null_timeout_s": 120}
    # the listing's allocation faults on the x/y torque and never fires on the rig: the fix lets it brake
    with sim_testbed(tmp_path, deployment, "rate-nulling", params, fixes=("testbed_mask_torque",)) as (
            operator, statuses, out):
        commands: list[m.ThrusterCommand] = []
        operator.subscribe(operator.keys.thruster_cmd, lambda c, _k: commands.append(c), m.ThrusterCommand)
        start(operator, statuses, "rate-nulling", params)
        wait_for(lambda: sum(any(c.levels) for c in commands) > 3, timeout=60)  # the control law brakes the spin
        operator.publish(operator.keys.session("operator"), m.OperatorCommand(
            t=0.0, action="abort", args={"reason": "chamber door"}, operator="pytest"))
        wait_for(lambda: final(statuses), timeout=30)
        f = final(statuses)
        assert f.state == "aborted" and f.verdict == "aborted"
        assert "operator abort by pytest: chamber door" in f.detail
        wait_for(lambda: commands[-1].t > f.t + 2.0, timeout=30)  # a few more FSW cycles on the record
    with open(out, "rb") as fh:
        reader = make_reader(fh)
        cmds, events, controls = [], [], []
        for _s, ch, msg in reader.iter_messages(topics=[operator.keys.thruster_cmd, operator.keys.session("event"),
                                                        operator.keys.em_telemetry("control")]):
            d = m.decode(msg.data)
            (cmds if isinstance(d, m.ThrusterCommand) else events if isinstance(d, m.SessionEvent) else
             controls).append(d)
    aborted = next(e for e in events if e.kind == "procedure_aborted")
    assert "chamber door" in aborted.text and aborted.severity == "critical"
    cycle = load_fswparam().cyc_period
    before = [c for c in cmds if c.t < aborted.t]
    after = [c for c in cmds if c.t > aborted.t + cycle + 1e-6]
    assert any(any(c.levels) for c in before)
    assert after and all(not any(c.levels) for c in after)  # off from the first FSW cycle after the abort on
    assert not any(controls[-1].thruster_cmd)
