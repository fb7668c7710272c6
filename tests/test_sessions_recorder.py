"""The recorder: a real recording read back by Foxglove's TypeScript MCAP reader, crash safety under SIGKILL with
`hil sessions recover`, and loss that is counted (never silent, never blocking) when the disk falls behind."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import threading
import time
from collections import Counter
from pathlib import Path

import pytest
from mcap.reader import make_reader

from bridge import messages as m
from bridge.keys import message_type_for
from bridge.peers import wait_for_subscribers
from conftest import ROOT, put_raw, run_hil, spawn_hil, wait_for
from msg_examples import example
from sessions.recorder import Recorder
from sessions.writer import SessionWriter

JS = ROOT / "tests" / "js"
NODE = shutil.which("node")


def check_with_mcap_core(path: Path) -> dict:
    """Foxglove's @mcap/core indexed and stream readers on `path` (tests/js/check_mcap.mjs)."""
    if not (JS / "node_modules" / "@mcap" / "core").is_dir():
        subprocess.run(["npm", "ci", "--no-audit", "--no-fund"], cwd=JS, check=True, capture_output=True, timeout=300)
    out = subprocess.run([NODE, str(JS / "check_mcap.mjs"), str(path)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def recorder_health(node, name: str = "recorder") -> dict[str, float]:
    beats: dict[str, float] = {}
    node.subscribe(node.keys.health(name), lambda h, _k: beats.update(h.counters), m.NodeHealth)
    return beats


def stop_recorder(proc: subprocess.Popen) -> dict:
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    return json.loads(out.strip().splitlines()[-1])


def bus_traffic(node) -> Counter:
    """A session's worth of every message type on its own key, plus a JPEG frame and one garbage payload."""
    keys = node.keys
    sent: Counter = Counter()
    for face in (2, 3, 4):
        for i in range(50):
            node.publish(keys.sun(face), m.SunSensor(t=i * 0.1, face=face, voltage_mv=40.0))
            node.publish(keys.gyro(face), m.Gyro(t=i * 0.1, face=face, rate_rad_s=0.001 * i))
        sent[keys.sun(face)] += 50
        sent[keys.gyro(face)] += 50
    for i in range(200):
        node.publish(keys.truth(), m.TruthAttitude(t=i * 0.01, q=(0, 0, 0, 1), w=(0, 0, 0), angle_deg=0,
                                                   rate_deg_s=0))
        node.publish(keys.em_telemetry("attitude"), example(m.EmAttitude))
    sent[keys.truth()] += 200
    sent[keys.em_telemetry("attitude")] += 200
    jpeg = m.CameraFrame(t=1.0, frame_index=1, width=2, height=2, encoding="jpeg", data=b"\xff\xd8\xff\xd9",
                        annotated=True)
    node.publish(keys.vision_frame, jpeg)
    sent[keys.vision_frame] += 1
    node.publish(keys.session("procedure"), m.ProcedureStatus(t=2.0, procedure="ad-static", step="done",
                                                              state="passed", verdict="pass", params={"a": 1}))
    sent[keys.session("procedure")] += 1
    put_raw(node, keys.fault, b"\x00not json")  # garbage on the bus is recorded too, flagged
    sent[keys.fault] += 1
    node.event("info", "test", "traffic sent")
    sent[keys.session("event")] += 1
    return sent


@pytest.mark.skipif(NODE is None, reason="Node.js is not installed")
def test_recording_reads_back_through_foxglove_mcap_core(tmp_path, make_node, deployment):
    out = tmp_path / "session.mcap"
    proc = spawn_hil("record", "--out", str(out), "--meta", "operator=ci", "--meta", "notes=js check",
                     *deployment.to_args())
    node = make_node("traffic")
    health = recorder_health(node)
    wait_for(lambda: health, timeout=20)
    assert wait_for_subscribers(node, [node.keys.sun(2)], 20)  # the recorder hears us (its heartbeat may come first)
    sent = bus_traffic(node)
    wait_for(lambda: health.get("recorded", 0) >= sum(sent.values()), timeout=20)
    # That count has heartbeats in it too: one more of the recorder's (a second on) finds whatever was in flight in.
    seen = health["recorded"]
    wait_for(lambda: health.get("recorded", 0) > seen, timeout=20)
    said = stop_recorder(proc)

    js = check_with_mcap_core(out)
    idx = js["indexed"]
    assert js["stream"]["done"] and js["stream"]["dataSectionCrc"] != 0
    assert idx["messageCount"] == said["written"] == js["stream"]["messages"]
    assert idx["countsByTopic"] == said["by_topic"]
    for key, n in sent.items():  # everything this test sent arrived (the recorder also heard heartbeats etc.)
        assert said["by_topic"][key] == n, key
    assert said["dropped"] == 0 and said["undecodable"] == 1
    for ch in idx["channels"]:
        assert ch["schemaName"] and ch["schemaEncoding"] == "jsonschema" and ch["messageEncoding"] == "json"
        assert ch["schemaJson"]["title"] == ch["schemaName"]
        expected = message_type_for(ch["topic"])
        if expected is not None and ch["schemaName"] != "tsat.Undecodable":
            assert ch["schemaJson"] == m.json_schema(expected), ch["topic"]
    schemas = {(c["topic"].split("/", 2)[2], c["schemaName"]) for c in idx["channels"]}
    assert {("foxglove/tf/truth", "foxglove.FrameTransform"), ("foxglove/tf/estimate", "foxglove.FrameTransform"),
            ("foxglove/image/vision", "foxglove.CompressedImage"), ("foxglove/log", "foxglove.Log"),
            ("fault", "tsat.Undecodable")} <= schemas
    md = idx["metadata"]
    assert md["session"]["operator"] == "ci" and md["session"]["notes"] == "js check"
    assert len(md["software"]["git_revision"]) >= 7
    assert md["procedure"]["name"] == "ad-static" and json.loads(md["procedure"]["params"]) == {"a": 1}
    assert json.loads(md["recorder"]["written"]) == said["written"]


def test_sigkill_loses_at_most_the_last_second(tmp_path, make_node, deployment):
    out = tmp_path / "killed.mcap"
    proc = spawn_hil("record", "--out", str(out), *deployment.to_args())
    node = make_node("gyro-source")
    health = recorder_health(node)
    wait_for(lambda: health, timeout=20)
    # The recorder's heartbeat can reach us before its subscription does: what is sent before that is lost on the
    # bus, not by the recorder, so the source starts once its publisher matches the recorder's subscriber.
    assert wait_for_subscribers(node, [node.keys.gyro(3)], 20)
    sent: list[float] = []
    stop = threading.Event()

    def publish() -> None:  # 1 kHz of gyro samples stamped with the wall time they were sent
        while not stop.is_set():
            t = time.time()
            node.publish(node.keys.gyro(3), m.Gyro(t=t, face=3, rate_rad_s=0.0))
            sent.append(t)
            time.sleep(0.001)

    th = threading.Thread(target=publish)
    th.start()
    time.sleep(3.0)
    killed_at = time.time()
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    stop.set()
    th.join()

    before = out.read_bytes()
    r = run_hil("sessions", "recover", str(out))
    assert r.returncode == 1 and "DATA LOST" in r.stderr, r.stderr  # cut short: what was in memory is gone
    assert out.read_bytes() == before  # the original is evidence: never rewritten
    out = out.with_name("killed.recovered.mcap")
    with open(out, "rb") as f:
        reader = make_reader(f)
        got = {m.decode(msg.data).t for _s, ch, msg in reader.iter_messages() if ch.topic == node.keys.gyro(3)}
        assert reader.get_summary().statistics.message_count >= len(got)
    must_have = [t for t in sent if t < killed_at - 1.5]
    assert len(must_have) > 100  # material enough (the loop runs at a few hundred Hz, fewer on a busy machine)
    missing = [t for t in must_have if t not in got]
    assert not missing, f"{len(missing)} messages older than 1.5 s lost, first at {killed_at - missing[0]:.2f} s"
    if NODE:
        js = check_with_mcap_core(out)
        assert js["stream"]["done"] and js["indexed"]["messageCount"] == js["stream"]["messages"]


class _StalledDisk(SessionWriter):
    """A writer whose disk hangs until released."""

    def __init__(self, path: Path, release: threading.Event) -> None:
        super().__init__(path)
        self._release = release

    def write(self, key: str, payload: bytes, log_ns: int) -> None:
        self._release.wait()
        super().write(key, payload, log_ns)


def test_disk_falling_behind_is_counted_and_never_blocks_the_bus(tmp_path):
    release = threading.Event()
    reports: list[tuple[int, Counter]] = []
    rec = Recorder(_StalledDisk(tmp_path / "slow.mcap", release), queue_max=100,
                   on_drop=lambda n, by_topic: reports.append((n, by_topic))).start()
    payload = m.encode(m.Gyro(t=0.0, face=3, rate_rad_s=0.0))
    t0 = time.perf_counter()
    for i in range(5000):
        rec.offer(f"tsat/rig1/sensor/gyro/{i % 2 + 3}", payload)
    offer_s = time.perf_counter() - t0
    assert offer_s < 0.5  # the callback never waited for the stalled disk
    wait_for(lambda: reports, timeout=5)
    assert rec.dropped_total >= 4899  # the queue held 100 (plus the one the writer thread holds)
    release.set()
    stats = rec.close()
    assert stats.written + rec.dropped_total == 5000
    assert sum(n for n, _ in reports) == rec.dropped_total
    assert sum(reports[-1][1].values()) == rec.dropped_total
    with open(tmp_path / "slow.mcap", "rb") as f:
        md = {r.name: r.metadata for r in make_reader(f).iter_metadata()}
    assert int(md["recorder"]["dropped"]) == rec.dropped_total
    assert json.loads(md["recorder"]["dropped_by_topic"]) == dict(rec.dropped)
