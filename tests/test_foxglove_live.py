"""The live bus in the tools the lab already uses. `hil foxglove` seen by a real client of the Foxglove WebSocket
protocol (Foxglove's @foxglove/ws-protocol under Node.js): it connects, subscribes, and receives live bus messages
and Foxglove views that decode against the schemas the server advertised; the estimate error is the dashboard's; a
taken port is one line and exit 2. `hil echo` as `ros2 topic echo` / `ros2 topic hz` users expect it."""

from __future__ import annotations

import json
import math
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import jsonschema
import numpy as np
import pytest

from bridge import Deployment, Node, free_loopback_port
from bridge import messages as m
from bridge.testbed import TestbedConfig
from dashboard import foxglove_layout
from tests.conftest import ROOT

JS = ROOT / "tests" / "js"
NODE = shutil.which("node")
needs_node = pytest.mark.skipif(not NODE or not (JS / "node_modules" / "@foxglove" / "ws-protocol").exists(),
                                reason="Node.js or tests/js/node_modules missing (.ci/setup runs npm ci)")
WANTED = tuple(f"tsat/rig1/{k}" for k in (
    "truth/attitude", "em/telemetry/attitude", "vision/frame", "session/event", "actuator/thrusters",
    "foxglove/tf/truth", "foxglove/tf/estimate", "foxglove/image/vision", "foxglove/log", "foxglove/error"))


def quat_z(deg: float) -> m.Quat:
    h = math.radians(deg) / 2
    return (0.0, 0.0, math.sin(h), math.cos(h))


def publish_rig(node: Node, stop: threading.Event) -> None:
    """A small live bus: truth at 10 deg (20 Hz), the estimate 2 deg ahead, frames, thrusters and events."""
    ok, jpeg = cv2.imencode(".jpg", np.full((48, 64, 3), 128, np.uint8))
    assert ok
    k = node.keys
    i = 0
    while not stop.wait(0.05):
        t = time.time()
        node.publish(k.truth(), m.TruthAttitude(t=t, source="sim", q=quat_z(10.0), w=(0.0, 0.0, 0.0),
                                                angle_deg=10.0, rate_deg_s=0.0))
        node.publish(k.truth("sim"), m.TruthAttitude(t=t, source="sim", q=quat_z(90.0), w=(0.0, 0.0, 0.0),
                                                     angle_deg=90.0, rate_deg_s=0.0))
        node.publish(k.thrusters, m.ThrusterState(t=t, commanded=[0.5, 0.0], actual=[0.4, 0.0],
                                                  torque=(0.0, 0.0, 1e-7)))
        if i % 4 == 0:
            node.publish(k.em_telemetry("attitude"), m.EmAttitude(
                t=t, source="hw", fsw_time=i * 0.05, q_meas=quat_z(12.0), q_meas_valid=True, q_est=quat_z(12.0),
                w_est=(0.0, 0.0, math.radians(0.5)), cov_trace=0.1, seq=i))
            node.publish(k.vision_frame, m.CameraFrame(t=t, source="vision", frame_index=i, width=64, height=48,
                                                       encoding="jpeg", data=jpeg.tobytes(), annotated=True))
            node.event("warning", "test_event", f"event {i} <b>")
        i += 1


@pytest.fixture(scope="module")
def bus_endpoint() -> str:
    return f"tcp/127.0.0.1:{free_loopback_port()}"


@pytest.fixture(scope="module")
def live_bus(bus_endpoint: str):
    with Node("test-rig", Deployment(rendezvous=bus_endpoint)) as node:
        stop = threading.Event()
        pub = threading.Thread(target=publish_rig, args=(node, stop), daemon=True)
        pub.start()
        yield node
        stop.set()
        pub.join(timeout=5)


def start_foxglove(endpoint: str, port: int) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "bridge.cli", "foxglove", "--rendezvous", endpoint,
                             "--port", str(port)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=ROOT)


def stop(proc: subprocess.Popen) -> str:
    proc.send_signal(signal.SIGINT)
    try:
        out, _ = proc.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return out


@needs_node
@pytest.mark.timeout(120)
def test_a_foxglove_client_receives_the_live_bus_against_its_schemas(live_bus, bus_endpoint):
    port = free_loopback_port()
    proc = start_foxglove(bus_endpoint, port)
    try:
        first = proc.stdout.readline()
        assert first.strip() == f"foxglove: ws://127.0.0.1:{port}", first
        client = subprocess.run([NODE, str(JS / "foxglove_client.mjs"), f"ws://127.0.0.1:{port}", "3", "60000",
                                 *WANTED], capture_output=True, text=True, timeout=90, cwd=JS)
        assert client.returncode == 0, client.stderr
    finally:
        stop(proc)
    lines = [json.loads(line) for line in client.stdout.splitlines()]
    info = next(x for x in lines if x["kind"] == "serverInfo")
    assert "clientPublish" not in info["capabilities"] and "services" not in info["capabilities"]
    channels = {c["topic"]: c for c in lines if c["kind"] == "channel"}
    advertised = [t for x in lines if x["kind"] == "advertise" for t in x["topics"]]
    # Every bus key is a channel of its own name (the recorder's topic names), each once; one 3D truth, the
    # selected one (the simulator's own truth is a channel, but not a frame transform).
    assert sorted(channels) == sorted(WANTED) and len(advertised) == len(set(advertised))
    assert "tsat/rig1/sim/truth/attitude" in advertised
    assert set(foxglove_layout.topics().values()) <= set(advertised)  # the shipped layout shows what is served
    assert {t for t in advertised if "/foxglove/tf/" in t} == {"tsat/rig1/foxglove/tf/truth",
                                                                "tsat/rig1/foxglove/tf/estimate"}
    expect = {"truth/attitude": "tsat.TruthAttitude", "foxglove/tf/truth": "foxglove.FrameTransform",
              "foxglove/image/vision": "foxglove.CompressedImage", "foxglove/log": "foxglove.Log",
              "vision/frame": "tsat.CameraFrame", "foxglove/error": "tsat.EstimateError"}
    for suffix, name in expect.items():
        assert channels[f"tsat/rig1/{suffix}"]["schemaName"] == name
    messages = [x for x in lines if x["kind"] == "message"]
    for msg in messages:
        ch = channels[msg["topic"]]
        assert ch["encoding"] == "json" and ch["schemaEncoding"] == "jsonschema"
        jsonschema.validate(json.loads(msg["data"]), json.loads(ch["schema"]))
    by_topic: dict[str, list[dict]] = {}
    for msg in messages:
        by_topic.setdefault(msg["topic"].removeprefix("tsat/rig1/"), []).append(json.loads(msg["data"]))
    assert all(len(v) == 3 for v in by_topic.values()) and len(by_topic) == len(WANTED)
    # The tsat channels carry the bus messages themselves (they decode as the testbed's types) ...
    truth = m.decode(json.dumps(by_topic["truth/attitude"][0]).encode(), m.TruthAttitude)
    assert truth.angle_deg == 10.0
    assert m.decode(json.dumps(by_topic["vision/frame"][0]).encode(), m.CameraFrame).data[:2] == b"\xff\xd8"
    # ... the views are the recorder's, from the selected truth only ...
    assert by_topic["foxglove/tf/truth"][0]["rotation"]["z"] == pytest.approx(quat_z(10.0)[2])
    assert by_topic["foxglove/tf/estimate"][0]["child_frame_id"] == "sbf_estimate"
    assert by_topic["foxglove/image/vision"][0]["format"] == "jpeg"
    assert by_topic["foxglove/log"][0]["level"] == 3 and "[test_event]" in by_topic["foxglove/log"][0]["message"]
    # ... and the error is the dashboard's: estimate 12 deg against truth 10 deg, rate 0.5 deg/s against 0.
    err = by_topic["foxglove/error"][0]
    assert err["attitude_deg"] == pytest.approx(2.0, abs=1e-6) and err["rate_deg_s"] == pytest.approx(0.5)


def test_a_taken_port_is_one_line_and_exit_2(endpoint):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        proc = start_foxglove(endpoint, s.getsockname()[1])
        out, err = proc.communicate(timeout=60)
    assert proc.returncode == 2, (out, err)
    lines = [line for line in err.splitlines() if line.startswith("hil foxglove:")]
    assert len(lines) == 1 and "choose another --port" in lines[0] and "Traceback" not in err


def hil(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "bridge.cli", *args], capture_output=True, text=True, timeout=60,
                          cwd=ROOT)


def test_hil_echo_as_ros2_topic_echo_and_hz(live_bus, bus_endpoint):
    bus = ("--rendezvous", bus_endpoint, "--timeout", "30")
    once = hil("echo", "truth/attitude", "--once", "--field", "q.3", "--json", *bus)
    assert once.returncode == 0, once.stderr
    (line,) = once.stdout.splitlines()
    assert json.loads(line) == {"key": "tsat/rig1/truth/attitude", "data": pytest.approx(quat_z(10.0)[3])}
    # The rate over the messages' testbed time, in `ros2 topic hz`'s words: truth is published at about 20 Hz.
    hz = hil("echo", "truth/attitude", "--rate", "--window", "20", "--count", "2", *bus)
    assert hz.returncode == 0, hz.stderr
    lines = hz.stdout.splitlines()
    assert len(lines) == 4 and lines[0].startswith("average rate: ") and lines[1].startswith("\tmin: ")
    assert 5.0 < float(lines[2].removeprefix("average rate: ")) < 25.0
    assert lines[3].endswith("window: 20")


def test_hil_demo_starts_foxglove_only_when_asked(tmp_path: Path):
    plain = {s.name for s in TestbedConfig().specs(tmp_path / "s.mcap")}
    assert "foxglove" not in plain
    cfg = TestbedConfig(nodes=(*TestbedConfig().nodes, "foxglove"), foxglove_port=9123)
    spec = next(s for s in cfg.specs(tmp_path / "s.mcap") if s.name == "foxglove")
    assert spec.argv == ["foxglove", "--port", "9123"]


def test_the_shipped_layout_is_the_generated_one():
    shipped = json.loads((ROOT / "dashboard" / "foxglove-layout.json").read_text())
    assert shipped == foxglove_layout.layout(), "regenerate: python -m dashboard.foxglove_layout > " \
                                                "dashboard/foxglove-layout.json"
    panels = set(shipped["configById"])

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])

    assert sorted(leaves(shipped["layout"])) == sorted(panels)
    assert {p.split("!")[0] for p in panels} == {"3D", "Image", "Plot", "RosOut"}
