"""The whole testbed as a user meets it: `hil demo` end to end, failover of the truth and of a sensor to
simulation and back, and a killed node restarted while the recording goes on."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
import time
from collections import defaultdict
from pathlib import Path

import pytest
from mcap.reader import make_reader

from bridge import Deployment, Node, free_loopback_port
from bridge import messages as m
from conftest import ROOT, hil_argv, run_hil, wait_for

CONTROL_CYCLE_S = 0.5  # the EM's 2 Hz cycle (thesis 5.1.3)


def read_session(path: Path) -> dict[str, list[dict]]:
    """Every message of a recording, decoded from its JSON, by topic."""
    out: dict[str, list[dict]] = defaultdict(list)
    with path.open("rb") as f:
        for schema, channel, msg in make_reader(f).iter_messages():
            if schema is not None and schema.encoding == "jsonschema" and schema.name.startswith("tsat."):
                out[channel.topic].append(json.loads(msg.data))
    return out


def start_demo(tmp_path: Path, endpoint: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen(hil_argv("demo", "--rendezvous", endpoint, "--recordings", str(tmp_path), *args),
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})


def session_path(output: str) -> Path:
    line = next(x for x in output.splitlines() if x.startswith("session recorded: "))
    return Path(line.removeprefix("session recorded: "))


def test_demo_fast_ad_static_to_verdict(tmp_path: Path, endpoint: str) -> None:
    # Seed 1 (the default) converges in attitude at 32 s and in rate at 42 s of testbed time: a minute shows it with
    # margin, and every topic of the embedded testbed is on the record long before.
    demo = start_demo(tmp_path, endpoint, "--fast", "--procedure", "ad-static", "--no-dashboard",
                      "--param", "duration_s=60", "--param", "converge_by_s=50")
    out, _ = demo.communicate(timeout=600)
    assert "verdict: pass" in out, out[-3000:]
    assert demo.returncode == 0
    rec = session_path(out)
    topics = read_session(rec)
    prefix = "tsat/rig1/"
    expected = ["truth/attitude", "sim/truth/attitude", "sensor/mag", "vision/angle", "actuator/thrusters",
                "session/event", "session/procedure"]
    expected += [f"sensor/sun/{f}" for f in range(6)] + [f"sensor/gyro/{f}" for f in range(6)]
    expected += [f"em/telemetry/{r}" for r in ("status", "sensors", "attitude", "control")]
    missing = [t for t in expected if not topics.get(prefix + t)]
    assert not missing, f"no messages on {missing}"
    for f in range(6):
        assert {x["source"] for x in topics[f"{prefix}sensor/sun/{f}"]} <= {"hw", "sim"}
    assert {x["source"] for x in topics[prefix + "truth/attitude"]} <= {"vision", "sim"}
    analysis = run_hil("analyze", str(rec), "--json", timeout=120)
    assert analysis.returncode == 0, analysis.stderr
    report = json.loads(analysis.stdout)
    assert report["procedure"] == "ad-static" and report["verdict"] == "pass"
    ad = report["attitude_determination"]
    assert ad["converged_s"] is not None and ad["error_deg_final"] < 1.0


def max_gap(times: list[float]) -> float:
    times = sorted(times)
    return max((b - a for a, b in zip(times, times[1:])), default=float("inf"))


def back_on_hardware(events: list[m.SessionEvent], channel: str, since: float) -> bool:
    """Whether `channel` failed over to simulation after `since` and came back to hardware after that."""
    sel = [e.data["selected"] for e in events
           if e.kind == "source_switch" and e.t > since and e.data.get("channel") == channel]
    return "sim" in sel and "hw" in sel[sel.index("sim"):]


def stop_demo(demo: subprocess.Popen) -> str:
    """Ctrl-C, as a user stops it: the testbed stops its nodes, the recorder last, and says where the session is."""
    demo.send_signal(signal.SIGINT)
    return demo.communicate(timeout=120)[0]


def test_demo_without_camera(tmp_path: Path, endpoint: str) -> None:
    # `hil demo --no-camera`, as `hil run --no-camera`: no frames, no encoder, the truth the simulation's
    demo = start_demo(tmp_path, endpoint, "--fast", "--no-camera", "--no-dashboard", "--duration", "10")
    out, _ = demo.communicate(timeout=300)
    assert demo.returncode == 0, out[-3000:]
    up = next(x for x in out.splitlines() if " up in fast " in x)
    assert "rig, em, route, record, session" in up and "vision" not in up, up
    topics = read_session(session_path(out))
    prefix = "tsat/rig1/"
    assert not [t for t in topics if t.startswith((prefix + "camera", prefix + "vision"))]
    truth = topics[prefix + "truth/attitude"]
    assert len(truth) > 500 and {x["source"] for x in truth} == {"sim"}


def test_realtime_failover_camera_blackout_and_dead_sun_sensor(tmp_path: Path, endpoint: str) -> None:
    # --duration only bounds the run: it is stopped once what the recording is checked for below has been seen live
    demo = start_demo(tmp_path, endpoint, "--duration", "90", "--port", str(free_loopback_port()))
    try:
        assert demo.stdout.readline().startswith("dashboard: http://127.0.0.1:")
        with Node("operator", Deployment(rendezvous=endpoint)) as op:
            got_truth: list[m.TruthAttitude] = []
            events: list[m.SessionEvent] = []
            op.subscribe(op.keys.truth(), lambda x, _k: got_truth.append(x), m.TruthAttitude)
            op.subscribe(op.keys.session("event"), lambda x, _k: events.append(x), m.SessionEvent)
            wait_for(lambda: any(x.source == "vision" for x in got_truth), timeout=25)
            t0 = time.time()
            for target, kind in (("camera", "blackout"), ("sun/3", "dead")):
                op.publish(op.keys.fault, m.FaultInjection(t=t0, source="sim", target=target, kind=kind,
                                                           t_start=t0 + 2.0, t_end=t0 + 7.0))
            try:  # both channels back on hardware, and the camera's truth a second past what is checked below
                wait_for(lambda: all(back_on_hardware(events, ch, t0) for ch in ("truth", "sun/3"))
                         and any(x.source == "vision" and x.t > t0 + 9.5 for x in got_truth), timeout=60)
            except AssertionError:
                pass  # the recording says what is missing
        out = stop_demo(demo)
    finally:
        if demo.poll() is None:
            demo.kill()
    assert demo.returncode == 0, out[-3000:]
    topics = read_session(session_path(out))
    events = [e for e in topics["tsat/rig1/session/event"] if e["kind"] == "source_switch" and e["t"] > t0]
    for channel in ("truth", "sun/3"):
        sel = [e["data"]["selected"] for e in events if e["data"]["channel"] == channel]
        # failed over, and came back (a camera starved of CPU for over stale_s later on this shared machine is a
        # real silence at the router, and recovering from it takes recover_s of healthy angles)
        assert "sim" in sel and "hw" in sel[sel.index("sim"):], (channel, sel)
    truth = topics["tsat/rig1/truth/attitude"]
    during = [x for x in truth if t0 + 2.6 < x["t"] < t0 + 6.8]
    assert during and all(x["source"] == "sim" for x in during)
    assert any(x["source"] == "vision" for x in truth if x["t"] > t0 + 8.5)
    for f in range(6):
        assert max_gap([x["t"] for x in topics[f"tsat/rig1/sensor/sun/{f}"]]) <= CONTROL_CYCLE_S
    assert max_gap([x["t"] for x in truth]) <= CONTROL_CYCLE_S


def test_vision_killed_restarted_truth_falls_back(tmp_path: Path, endpoint: str) -> None:
    # --duration only bounds the run: it is stopped once the restart and two seconds of truth after the kill are in
    demo = start_demo(tmp_path, endpoint, "--duration", "90", "--no-dashboard")
    try:
        assert "up in real time" in demo.stdout.readline() + demo.stdout.readline()
        with Node("watch", Deployment(rendezvous=endpoint)) as watch:
            truth: list[m.TruthAttitude] = []
            events: list[m.SessionEvent] = []
            watch.subscribe(watch.keys.truth(), lambda x, _k: truth.append(x), m.TruthAttitude)
            watch.subscribe(watch.keys.session("event"), lambda x, _k: events.append(x), m.SessionEvent)
            listing = lambda: json.loads(run_hil("list", "--json", "--wait", "1.2", "--rendezvous", endpoint).stdout)
            nodes = wait_for(lambda: (lambda n: n if n.get("vision") else None)(listing()), timeout=60)
            victim = nodes["vision"]["pid"]
            wait_for(lambda: any(x.source == "vision" for x in truth), timeout=30)  # the camera's truth, to lose
            killed_at = time.time()
            os.kill(victim, signal.SIGKILL)
            back = wait_for(lambda: (lambda n: n if n.get("vision") and n["vision"]["pid"] != victim else None)(
                listing()), timeout=20)
            assert time.time() - killed_at < 10 and back
            try:  # the supervisor's account on the bus, and a second of truth past the window checked below
                wait_for(lambda: any(e.kind == "node_restarted" for e in events)
                         and any(x.t > killed_at + 3.0 for x in truth), timeout=30)
            except AssertionError:
                pass  # the recording says what is missing
        out = stop_demo(demo)
    finally:
        if demo.poll() is None:
            demo.kill()
    topics = read_session(session_path(out))
    events = topics["tsat/rig1/session/event"]
    assert any(e["kind"] == "node_died" and e["data"]["node_name"] == "vision" for e in events)
    assert any(e["kind"] == "node_restarted" and e["data"]["node_name"] == "vision" for e in events)
    truth = topics["tsat/rig1/truth/attitude"]
    assert any(x["source"] == "sim" for x in truth if killed_at < x["t"] < killed_at + 2)
    # the other nodes lost nothing: the rig's 100 Hz truth is complete across the kill
    sim_t = sorted(x["t"] for x in topics["tsat/rig1/sim/truth/attitude"])
    assert max_gap(sim_t) < 0.05
    assert len(sim_t) >= 0.95 * (sim_t[-1] - sim_t[0]) * 100


def start_run(tmp_path: Path, endpoint: str, *args: str) -> tuple[subprocess.Popen, Path]:
    """`hil run ARGS --fast --no-camera` on this test's bus, its output and errors piped, and where it records."""
    out = tmp_path / "s.mcap"
    run = subprocess.Popen(hil_argv("run", *args, "--fast", "--no-camera", "--rendezvous", endpoint,
                                    "--recordings", str(tmp_path), "--out", str(out)),
                           cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return run, out


def ad_static(duration_s: float) -> tuple[str, ...]:
    """`hil run` arguments of ad-static for `duration_s` of testbed time."""
    return "ad-static", "--param", f"duration_s={duration_s}", "--param", f"converge_by_s={duration_s}"


def child_pid(run: subprocess.Popen, command: str) -> int:
    """The pid of the run's node started as `hil COMMAND ...` (its supervisor's child)."""
    children = subprocess.run(["ps", "-o", "pid=,args=", "--ppid", str(run.pid)], capture_output=True,
                              text=True).stdout.splitlines()
    return next(int(c.split()[0]) for c in children if f"bridge.cli {command} " in c)


def observing(run: subprocess.Popen) -> None:
    """Read the run's output until its procedure observes (its nodes all up, the procedure under way)."""
    while "observe" not in (line := run.stdout.readline()):
        assert line, run.stderr.read()


def test_run_whose_reader_goes_away_still_reaches_its_verdict(tmp_path: Path, endpoint: str) -> None:
    # `hil run ... | head -2`: the output's reader leaves after two lines. A progress line written after that
    # raised BrokenPipeError inside the status handler, so the verdict was never seen and the fast testbed
    # stepped on for ever. Now the output ends there and the run goes on to its verdict and a whole recording.
    run, out = start_run(tmp_path, endpoint, *ad_static(3))
    for _ in range(2):
        run.stdout.readline()
    run.stdout.close()
    try:
        run.wait(timeout=120)
    finally:
        run.kill()
    err = run.stderr.read()
    run.stderr.close()
    assert "Traceback" not in err and "BrokenPipe" not in err, err
    statuses = [x for x in read_session(out)["tsat/rig1/session/procedure"] if x["procedure"] == "ad-static"]
    assert statuses[-1]["state"] in ("passed", "failed") and statuses[-1]["verdict"] in ("pass", "fail"), statuses[-1]
    assert run.returncode == (0 if statuses[-1]["verdict"] == "pass" else 1)


def test_a_hangup_stops_the_testbed_cleanly(tmp_path: Path, endpoint: str) -> None:
    # The operator's terminal or SSH session goes away mid-run: SIGHUP. By default it killed the supervisor at
    # once, its nodes with it (their death signal), and the recording ended mid-chunk without its summary. Now a
    # hangup is a stop like Ctrl-C: the procedure's node first, the recorder last, the recording whole.
    run, out = start_run(tmp_path, endpoint, *ad_static(300))
    try:
        observing(run)
        nodes = [int(p) for p in subprocess.run(["ps", "-o", "pid=", "--ppid", str(run.pid)], capture_output=True,
                                                text=True).stdout.split()]
        assert len(nodes) >= 5
        run.send_signal(signal.SIGHUP)
        said, err = run.communicate(timeout=120)
    finally:
        run.kill()
        run.wait()
    assert "verdict: none (stopped)" in said and run.returncode == 1, said[-2000:]
    assert "Traceback" not in err, err
    assert not [p for p in nodes if os.path.exists(f"/proc/{p}")]  # each stopped, and reaped by the supervisor
    with out.open("rb") as f:  # closed whole: summary and index, every message in it (however far the run got)
        reader = make_reader(f)
        summary, held = reader.get_summary(), sum(1 for _ in reader.iter_messages())
    assert summary is not None and summary.chunk_indexes and summary.statistics.message_count == held
    ends = [s for s in read_session(out)["tsat/rig1/session/procedure"] if s["step"] == "done"]
    assert ends and ends[-1]["state"] == "aborted"  # the procedure's node stopped first, the recorder after it


@pytest.mark.parametrize("node, command", [("session", "session-manager"), ("rig", "rig run")])
def test_a_node_the_run_cannot_outlive_ends_it(tmp_path: Path, endpoint: str, node: str, command: str) -> None:
    # The session manager holds the procedure and, in fast mode, the rig owns testbed time: restarted, the first
    # knew nothing of the procedure (the run waited for ever for its verdict) and the second started the
    # simulation again at t = 0 under nodes already past it. Now either's death ends the run, said and recorded.
    run, out = start_run(tmp_path, endpoint, *ad_static(300))
    try:
        observing(run)
        os.kill(child_pid(run, command), signal.SIGKILL)
        said, err = run.communicate(timeout=120)
    finally:
        run.kill()
        run.wait()
    assert run.returncode == 1 and f"verdict: none (node {node} ended (signal SIGKILL) mid-run" in said, said
    assert f"hil: node {node} ended (signal SIGKILL)" in err and "Traceback" not in err, err
    events = read_session(out)["tsat/rig1/session/event"]
    assert [e for e in events if e["kind"] == "node_exited" and e["data"]["node_name"] == node]
    assert not [e for e in events if e["kind"] == "node_restarted"]


def test_thrusters_made_safe_when_the_session_manager_ends_mid_procedure(tmp_path: Path, endpoint: str) -> None:
    # The session manager is the node that aborts: gone mid-procedure, nothing commanded the thrusters off, and an
    # EM whose control law was on kept firing until the testbed stopped. Now the supervisor makes the abort's
    # safing itself (control law off, every thruster to 0, HV off) until the EM's telemetry reads them off.
    run, out = start_run(tmp_path, endpoint, "rate-nulling", "--fixes", "testbed_mask_torque",
                         "--param", "initial_rate_deg_s=1.0", "--param", "null_timeout_s=60")
    try:
        while "null rate" not in (line := run.stdout.readline()):
            assert line, run.stderr.read()
        time.sleep(0.3)  # a few testbed seconds of braking
        os.kill(child_pid(run, "session-manager"), signal.SIGKILL)
        said, err = run.communicate(timeout=120)
    finally:
        run.kill()
        run.wait()
    assert run.returncode == 1 and "verdict: none (node session ended" in said, said + err
    topics = read_session(out)
    events = topics["tsat/rig1/session/event"]
    lost = next(e for e in events if e["kind"] == "procedure_lost")
    assert lost["severity"] == "critical" and lost["node"] == "supervisor"
    assert any(e["kind"] == "thrusters_safe" and e["node"] == "supervisor" and e["t"] >= lost["t"] for e in events)
    states = topics["tsat/rig1/actuator/thrusters"]
    assert any(any(s["commanded"]) for s in states if s["t"] < lost["t"])  # it was firing
    # The supervisor is not in the lockstep, so at which cycle its commands reach the EM depends on the machine:
    # judged from the EM's first report of every thruster at 0 on, through the verdict tail after it.
    off = next(x["t"] for x in topics["tsat/rig1/em/telemetry/control"]
               if x["t"] >= lost["t"] and not any(x["thruster_cmd"]))
    after = [s for s in states if s["t"] > off]
    assert after and not any(any(s["commanded"]) for s in after), after[:3]


def test_a_fast_run_held_by_a_hung_node_says_so(tmp_path: Path, endpoint: str) -> None:
    # A participant that stops answering (here SIGSTOP: hung, its Zenoh session not yet timed out) holds testbed
    # time. That was said every 5 s in the rig's log only: on the console the run just stopped moving.
    run, _out = start_run(tmp_path, endpoint, *ad_static(300))
    said: list[str] = []
    em = None
    try:
        observing(run)
        threading.Thread(target=lambda: said.extend(run.stderr), daemon=True).start()
        em = child_pid(run, "em")
        os.kill(em, signal.SIGSTOP)
        wait_for(lambda: any("hil: fast clock held at t = " in line and "em" in line for line in said), timeout=30)
    finally:
        if em is not None:
            os.kill(em, signal.SIGCONT)
        run.kill()
        run.wait()


def test_a_dashboard_procedure_whose_manager_dies_is_made_safe(tmp_path: Path, endpoint: str) -> None:
    # In a plain `hil demo` the manager runs what the dashboard starts and is restarted when it dies; the abort of
    # the procedure it held used to die with it. Now the supervisor makes the EM safe, and the testbed goes on.
    demo = start_demo(tmp_path, endpoint, "--fast", "--no-camera", "--no-dashboard")
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(demo.stdout), daemon=True)
    said = lambda text: any(text in line for line in lines)  # noqa: E731
    try:
        up = next(line for line in demo.stdout if " up in fast " in line)
        reader.start()
        instance = up.split("(instance ")[1].split(")")[0]
        start = m.OperatorCommand(t=0.0, source="sim", action="start_procedure", operator="test",
                                  args={"name": "ad-static", "params": {"duration_s": "300"}})
        with Node("dashboard", Deployment(rendezvous=endpoint, instance=instance)) as dashboard:
            # as the dashboard's Start button: asked until the manager has heard it
            wait_for(lambda: dashboard.publish(dashboard.keys.session("operator"), start) or
                     (time.sleep(0.5) or said("ad-static: observe")), timeout=60)
        os.kill(child_pid(demo, "session-manager"), signal.SIGKILL)
        wait_for(lambda: said("node session restarted"), timeout=60)
        assert said("hil: the session manager ended mid-procedure: making the EM safe")
        wait_for(lambda: said("supervisor: EM telemetry reads all thrusters at 0"), timeout=60)
    finally:
        demo.send_signal(signal.SIGINT)
        demo.wait(120)
        reader.join(10)
    events = read_session(session_path("".join(lines)))["tsat/rig1/session/event"]
    lost = next(e for e in events if e["kind"] == "procedure_lost")
    assert lost["node"] == "supervisor" and lost["severity"] == "critical"
    assert any(e["kind"] == "thrusters_safe" and e["node"] == "supervisor" and e["t"] >= lost["t"] for e in events)
    assert any(e["kind"] == "node_restarted" and e["data"]["node_name"] == "session" for e in events)
