"""Fault injection on the recording: each fault reproduced, survived, nothing the recorder acknowledged lost (message
counts by topic before and after, across segments), and the reason on record.

Faults: a SessionEvent at t = 2e10 s (beyond MCAP's uint64 nanoseconds); the recorder SIGKILLed mid-session and
restarted on the same --out; start_session onto an existing file; a full disk (a 4 MB tmpfs); a file-size limit
(RLIMIT_FSIZE); a read-only recordings folder; 4 KB flipped inside a chunk; random, empty and 100-byte input to
`hil sessions recover`; `hil demo` on a recordings disk that fills up and frees again; node logs on a full disk.
"""

from __future__ import annotations

import hashlib
import json
import os
import resource
import shutil
import signal
import subprocess
import threading
import time
from collections import Counter
from pathlib import Path

import pytest

from bridge import messages as m
from bridge.cli import main
from bridge.clock import WallClock
from bridge.supervisor import _LogSink
from conftest import ROOT, hil_argv, put_raw, run_hil, spawn_hil, wait_for
from sessions.manager import SessionManager
from sessions.recorder import Recorder
from sessions.replay import replayable
from sessions.session_file import SessionFile, segment_path
from sessions.writer import SessionWriter


def hil(capsys, *args: str) -> tuple[int, str, str]:
    """`hil ARGS` in this process (the same code as the command; no interpreter start-up on a loaded machine)."""
    capsys.readouterr()
    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def recorded(path: Path, prefix: str = "tsat/rig1/sensor/") -> Counter:
    """Messages per topic in the session `path` (every segment), of the topics under `prefix`."""
    sf = SessionFile.open(path)
    return Counter({t: n for t, n in sf.counts.items() if t.startswith(prefix)})


def health_of(node, name: str) -> dict[str, float]:
    beats: dict[str, float] = {}
    node.subscribe(node.keys.health(name), lambda h, _k: beats.update(h.counters), m.NodeHealth)
    return beats


def wait_recording(health: dict[str, float]) -> None:
    """Until the recorder reports from its recording loop (its subscription is declared), and that has had time to
    reach the publishers."""
    wait_for(lambda: "segment" in health, timeout=40)
    time.sleep(0.5)


def gyros(node, n: int, sent: Counter, t0: float = 0.0) -> None:
    for i in range(n):
        face = 2 + i % 3
        node.publish(node.keys.gyro(face), m.Gyro(t=t0 + i * 0.01, face=face, rate_rad_s=0.001))
        sent[node.keys.gyro(face)] += 1


def raw_event(t: float) -> bytes:
    """A SessionEvent as any bus client can put it (the encoder of a careful node would refuse it)."""
    return json.dumps({"type": m.tag_of(m.SessionEvent), "t": t, "source": "sim", "severity": "info", "node": "ghost",
                       "kind": "probe", "text": "far future", "data": {}}).encode()


@pytest.fixture
def tmpfs(tmp_path):
    """A mount point for small or read-only file systems (root only); skipped where mount is not permitted."""
    mounted: list[Path] = []

    def mount(name: str, options: str) -> Path:
        point = tmp_path / name
        point.mkdir()
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(point)], capture_output=True)
        if r.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here ({r.stderr.decode().strip() or 'not root'})")
        mounted.append(point)
        return point

    yield mount
    for point in mounted:
        subprocess.run(["umount", "-l", str(point)], check=False)


def test_one_message_and_a_sigkill_lose_nothing(tmp_path, make_node, deployment, capsys):
    out = tmp_path / "s.mcap"
    node = make_node("traffic")
    health = health_of(node, "recorder")
    proc = spawn_hil("record", "--out", str(out), *deployment.to_args())
    try:
        wait_recording(health)
        sent: Counter = Counter()
        gyros(node, 300, sent)
        put_raw(node, node.keys.session("event"), raw_event(2e10))  # int(t * 1e9) overflows uint64
        gyros(node, 300, sent, t0=3.0)
        wait_for(lambda: health.get("recorded", 0) >= 601 and health.get("refused", 0) >= 1, timeout=20)
        time.sleep(1.5)  # three flush periods: everything heard so far is in closed chunks on disk
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate(timeout=10)
    first = digest(out)
    health.clear()
    proc = spawn_hil("record", "--out", str(out), *deployment.to_args())  # as the supervisor restarts it
    try:
        wait_recording(health)
        gyros(node, 300, sent, t0=6.0)
        wait_for(lambda: health.get("recorded", 0) >= 300, timeout=20)
    finally:
        proc.send_signal(signal.SIGINT)
        said = json.loads(proc.communicate(timeout=30)[0].strip().splitlines()[-1])
    assert proc.returncode == 0 and said["path"] == str(segment_path(out, 2)) and said["dropped"] == 0
    assert digest(out) == first  # the first segment was never reopened
    assert recorded(out) == sent  # 900 gyro samples, by topic, across both segments
    sf = SessionFile.open(out)
    assert [s.path.name for s in sf.segments] == ["s.mcap", "s.seg2.mcap"]
    assert sf.segments[0].session_id == sf.segments[1].session_id != ""
    replayed = Counter(t for t, _ns, _d in sf.raw(replayable(sf)) if t.startswith("tsat/rig1/sensor/"))
    assert replayed == sent  # what `hil replay` republishes: both segments, in order
    refused = [e for _t, e in sf.messages({sf.key("session/event")}) if e.kind == "recorder_refused"]
    assert refused and "20000000000" in refused[0].text
    kept = [json.loads(bytes(d)) for t, _n, d in sf.raw({sf.key("session/event")}) if b"data_b64" in bytes(d)]
    assert len(kept) == 1 and "outside MCAP" in kept[0]["reason"]  # the refused payload itself is kept, wrapped

    code, text, _err = hil(capsys, "analyze", "--json", str(out))
    summary = json.loads(text)
    assert code == 1 and summary["integrity"]["status"] == "incomplete"
    assert any("s.mcap ended without its summary" in p for p in summary["integrity"]["problems"])
    assert summary["integrity"]["gaps"][0]["seconds"] > 0 and summary["verdict_note"].startswith("over an")


def test_no_payload_stops_the_writer(tmp_path):
    """Whatever reaches the recorder (bounds are the decoder's job; the writer must not depend on them)."""
    tag = m.tag_of(m.SessionEvent).encode()
    hostile = [raw_event(2e10), raw_event(-1e300),
               b'{"type":"' + tag + b'","t":1.0,"data":' + b"[" * 20000 + b"]" * 20000 + b"}",
               b'{"type":"' + tag + b'","t":1e400}', b'{"type":"' + tag + b'","t":NaN}', b"\xff" * 10, b""]
    w = SessionWriter(tmp_path / "hostile.mcap", fsync=False)
    for i, payload in enumerate(hostile):
        w.write("tsat/rig1/session/event", payload, 10**18 + i)
        w.write("tsat/rig1/sensor/gyro/3", m.encode(m.Gyro(t=float(i), face=3, rate_rad_s=0.0)), 10**18 + i)
    w.close()
    sf = SessionFile.open(tmp_path / "hostile.mcap")
    assert sf.counts == {"tsat/rig1/session/event": len(hostile), "tsat/rig1/sensor/gyro/3": len(hostile)}
    assert w.stats.refused >= 1 and w.stats.refused + w.stats.undecodable >= len(hostile) - 1
    assert sf.integrity()["status"] == "complete"


def test_start_session_onto_an_existing_file_is_refused(tmp_path, make_node, deployment):
    existing = tmp_path / "taken.mcap"
    existing.write_bytes(b"an earlier session")
    with pytest.raises(FileExistsError):
        SessionWriter(existing)
    manager_node, operator = make_node("session"), make_node("operator")
    events: list[m.SessionEvent] = []
    operator.subscribe(operator.keys.session("event"), lambda e, _k: events.append(e), m.SessionEvent)
    clock, stop = WallClock(), threading.Event()
    manager = SessionManager(manager_node, clock, deployment.to_args(), tmp_path)
    loop = threading.Thread(target=manager.loop, args=(stop,))
    loop.start()
    try:
        def ask() -> bool:
            operator.publish(operator.keys.session("operator"), m.OperatorCommand(
                t=0.0, action="start_session", args={"out": str(existing)}, operator="ci"))
            return any(e.kind == "session_refused" for e in events)
        wait_for(ask, timeout=20, every=0.5)
    finally:
        stop.set()
        clock.stop()
        loop.join(10)
        manager.close()
    assert existing.read_bytes() == b"an earlier session" and manager.recorder is None
    assert "exists" in next(e for e in events if e.kind == "session_refused").text


def _padded(i: int, pad: bytes) -> tuple[str, bytes]:
    key = f"tsat/rig1/sensor/gyro/{2 + i % 3}"
    return key, json.dumps({"type": m.tag_of(m.Gyro), "t": i * 0.001, "source": "sim", "face": 2 + i % 3,
                            "rate_rad_s": 0.0, "pad": pad.hex()}).encode()


def test_full_disk_stops_cleanly_and_resumes_in_a_new_segment(tmpfs):
    disk = tmpfs("small", "size=4m")
    filler = disk / "filler"
    filler.write_bytes(os.urandom(2 << 20))
    events: list[tuple[str, str, str]] = []
    base = disk / "full.mcap"
    index = [1]

    def reopen() -> SessionWriter:
        index[0] += 1
        return SessionWriter(segment_path(base, index[0]), flush_every_s=0.05)

    rec = Recorder(SessionWriter(base, flush_every_s=0.05), events=lambda s, k, t, d: events.append((s, k, t)),
                   reopen=reopen).start()
    offered: Counter = Counter()
    i = 0
    while not any(k == "recorder_disk_fault" for _s, k, _t in events) and i < 20000:
        key, payload = _padded(i, os.urandom(300))  # incompressible: the disk fills
        rec.offer(key, payload)
        offered[key] += 1
        i += 1
        if i % 200 == 0:
            time.sleep(0.05)
    fault = next(t for s, k, t in events if k == "recorder_disk_fault")
    assert "disk full" in fault and "keeps running" in fault
    filler.unlink()  # space returns
    for _ in range(200):
        key, payload = _padded(i, os.urandom(300))
        rec.offer(key, payload)
        offered[key] += 1
        i += 1
    wait_for(lambda: any(k == "recorder_resumed" for _s, k, _t in events), timeout=20)
    rec.close()
    sf = SessionFile.open(base)
    assert len(sf.segments) >= 2 and not any(seg.damaged for seg in sf.segments)
    got = Counter({t: n for t, n in sf.counts.items()})
    assert got == rec.written_by_topic()  # every message the recorder kept is readable
    assert got + rec.dropped == offered  # and every other one was counted, per topic
    assert not any(seg.cut_short for seg in sf.segments)  # the cut-back segment got its summary once space returned
    assert "disk full" in sf.segments[0].metadata["recorder"]["disk_fault"]
    assert any("stopped by a disk fault: disk full" in p for p in sf.integrity()["problems"])
    assert sum(sf.counts.values()) > 1000


def test_file_size_limit_rolls_over_to_new_segments(tmp_path, make_node, deployment):
    out = tmp_path / "limited.mcap"
    limit = 256 << 10

    def limit_file_size() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    node = make_node("traffic")
    health = health_of(node, "recorder")
    proc = spawn_hil("record", "--out", str(out), "--flush-every", "0.1", *deployment.to_args(),
                     preexec_fn=limit_file_size)
    sent: Counter = Counter()
    try:
        wait_recording(health)
        for burst in range(12):  # about 700 kB of incompressible payload, at a pace the queue absorbs
            for i in range(200):
                key, payload = _padded(burst * 200 + i, os.urandom(300))
                put_raw(node, key, payload)
                sent[key] += 1
            time.sleep(0.2)
        wait_for(lambda: health.get("recorded", 0) + health.get("dropped", 0) >= sum(sent.values()), timeout=30)
    finally:
        proc.send_signal(signal.SIGINT)
        outs, errs = proc.communicate(timeout=30)
    said = json.loads(outs.strip().splitlines()[-1])
    assert proc.returncode == 1 and any("file-size limit" in f for f in said["disk_faults"]), errs
    assert "Traceback" not in errs
    sf = SessionFile.open(out)
    assert len(sf.segments) >= 3 and all(seg.path.stat().st_size <= limit for seg in sf.segments)
    got = recorded(out)
    sensors = "tsat/rig1/sensor/"
    assert got == Counter({t: n for t, n in said["by_topic"].items() if t.startswith(sensors)})  # kept = readable
    assert got + Counter({t: n for t, n in said["dropped_by_topic"].items() if t.startswith(sensors)}) == sent


def test_read_only_recordings_folder_is_one_line(tmpfs, deployment, capsys):
    ro = tmpfs("ro", "size=1m,ro")
    code, _out, err = hil(capsys, "record", "--out", str(ro / "x.mcap"), *deployment.to_args())
    assert code == 2 and "read-only" in err.strip().splitlines()[-1] and str(ro) in err
    r = run_hil("demo", "--recordings", str(ro), "--no-dashboard", "--duration", "5", *deployment.to_args(),
                timeout=60)  # the start path as a user meets it: before any node starts
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2 and "Traceback" not in r.stderr and len(lines) == 1, r.stderr
    assert str(ro) in lines[0] and "read-only" in lines[0] and "--recordings" in lines[0]
    assert list(ro.iterdir()) == []


def _chunked_session(path: Path, chunks: int = 12, per_chunk: int = 400) -> Counter:
    w = SessionWriter(path, flush_every_s=1e9, fsync=False)
    sent: Counter = Counter()
    for c in range(chunks):
        for i in range(per_chunk):
            key, payload = _padded(c * per_chunk + i, os.urandom(16))
            w.write(key, payload, (1_000 + c) * 10**9 + i * 10**6)  # chunk c holds second c of log time
            sent[key] += 1
        w.flush()
    w.close()
    return sent


def test_a_flipped_block_is_found_skipped_and_never_hides(tmp_path, capsys):
    path = tmp_path / "flipped.mcap"
    sent = _chunked_session(path)
    sf = SessionFile.open(path)
    victim = sorted(sf.segments[0].chunks, key=lambda c: c.offset)[6]
    data = bytearray(path.read_bytes())
    at = victim.offset + 200
    data[at:at + 4096] = bytes(b ^ 0xFF for b in data[at:at + 4096])
    path.write_bytes(bytes(data))
    before = digest(path)

    code, out, _err = hil(capsys, "analyze", "--json", str(path))
    integrity = json.loads(out)["integrity"]
    assert code == 1 and integrity["status"] == "damaged"
    [bad] = integrity["damaged_chunks"]
    assert bad["bytes"][0] == victim.offset and bad["seconds"] == pytest.approx(0.399, abs=0.01)
    _code, text, _err = hil(capsys, "analyze", str(path))
    assert "DAMAGED SESSION" in text and f"bytes {victim.offset}-" in text

    code, out, err = hil(capsys, "sessions", "recover", str(path))
    assert code == 1 and "DATA LOST" in err and f"lost bytes {victim.offset}-" in out
    assert digest(path) == before  # the original stays as it was
    rec = SessionFile.open(tmp_path / "flipped.recovered.mcap")
    assert sum(rec.counts.values()) == sum(sent.values()) - 400  # everything but the one damaged chunk
    assert rec.integrity()["status"] == "complete"
    lost = json.loads(rec.metadata["recovery"]["lost"])
    assert lost[0]["bytes"][0] == victim.offset
    code, _out, err = hil(capsys, "sessions", "recover", str(path))  # again: the copy is never replaced either
    assert code == 2 and "exists" in err


@pytest.mark.parametrize("content", [b"", os.urandom(100), os.urandom(50_000), b"\x89MCAP0\r\n" + os.urandom(92)],
                         ids=["empty", "100-random", "50k-random", "magic-then-noise"])
def test_recover_refuses_what_is_no_recording(tmp_path, capsys, content):
    path = tmp_path / "junk.mcap"
    path.write_bytes(content)
    code, _out, err = hil(capsys, "sessions", "recover", str(path))
    assert code == 2 and len(err.strip().splitlines()) == 1 and str(path) in err
    assert path.read_bytes() == content and sorted(p.name for p in tmp_path.iterdir()) == ["junk.mcap"]


def test_demo_on_a_full_disk_keeps_running_and_resumes(tmpfs, endpoint, make_node):
    disk = tmpfs("demo", "size=40m")
    filler = disk / "filler"
    filler.write_bytes(os.urandom(32 << 20))  # 8 MB to fill (about 4 s of the demo), 32 MB once it is freed
    demo = subprocess.Popen(hil_argv("demo", "--rendezvous", endpoint, "--recordings", str(disk), "--no-dashboard",
                                     "--duration", "120"), cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    head: list[str] = []
    try:
        while not any("up in real time" in line for line in head) and demo.poll() is None:
            head.append(demo.stdout.readline())
        watcher = make_node("watch")  # after the testbed's supervisor holds the rendezvous
        heard: list[m.SessionEvent] = []
        watcher.subscribe(watcher.keys.session("event"), lambda e, _k: heard.append(e), m.SessionEvent)
        wait_for(lambda: any(e.kind == "recorder_disk_fault" for e in heard), timeout=90, every=0.2)
        freed = len(heard)
        filler.unlink()  # space returns
        wait_for(lambda: any(e.kind == "recorder_resumed" for e in heard[freed:]), timeout=30, every=0.2)
    finally:
        demo.send_signal(signal.SIGINT)
        out = "".join(head) + demo.communicate(timeout=90)[0]
    assert demo.returncode == 0, out
    assert "WARNING: recordings folder" in out and "Traceback" not in out
    session = Path(next(x for x in out.splitlines() if x.startswith("session recorded: ")).split(": ", 1)[1])
    sf = SessionFile.open(session)
    assert len(sf.segments) >= 2 and not any(seg.damaged for seg in sf.segments)
    integrity = sf.integrity()
    assert integrity["status"] == "incomplete" and any("disk full" in p for p in integrity["problems"])
    events = [e for _t, e in sf.messages({sf.key("session/event")})]
    kinds = Counter(e.kind for e in events)
    assert kinds["recorder_disk_fault"] >= 1 and kinds["recorder_resumed"] >= 1 and kinds["node_died"] == 0, kinds
    assert "disk full" in next(e.text for e in events if e.kind == "recorder_disk_fault")
    final = sf.segments[-1].metadata["recorder"]  # the recorder's own account, over every segment of its run
    assert Counter(sf.counts) == Counter(json.loads(final["written_by_topic"]))
    assert (disk / "logs" / "record.log").stat().st_size > 0  # the logs written before the disk filled are kept


def test_node_logs_on_a_full_disk_go_to_the_supervisor(tmpfs, capfd):
    disk = tmpfs("logs", "size=1m")
    (disk / "filler").write_bytes(b"\0" * ((1 << 20) - 4096))
    (disk / "more").write_bytes(b"\0" * 4096) if shutil.disk_usage(disk).free >= 4096 else None
    faults: list[str] = []
    r, w = os.pipe()
    sink = _LogSink(disk / "node.log", "rig", os.fdopen(r, "rb"), lambda name, path, exc: faults.append(name))
    with os.fdopen(w, "wb") as pipe:
        for i in range(2000):  # far more than the full disk takes
            pipe.write(f"line {i} of the rig's log\n".encode())
    sink.close()
    assert faults == ["rig"]  # said once
    err = capfd.readouterr().err
    assert "[rig] line 1999 of the rig's log" in err
