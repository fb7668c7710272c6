"""Several machines: network namespaces made by this test (one router host, two node hosts joined to it by veth
pairs), the rig on one host and the recorder on the other, both Zenoh clients of the router; the session recorded
across them holds the rig's messages. Skips, with the reason, only where the host forbids namespaces."""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from netns import in_ns, namespaces

NET = "10.231"  # only ever configured inside this test's own namespaces, so nothing leaves the machine


@pytest.fixture
def hosts():
    with namespaces(NET, "router", ("camera", "chamber")) as names:
        yield names


def hil_in(ns: str, *hil_args: str) -> subprocess.Popen:
    return in_ns(ns, "-m", "bridge.cli", *hil_args, stderr=subprocess.STDOUT)


def test_session_recorded_across_hosts(hosts, tmp_path: Path) -> None:
    out = tmp_path / "multi.mcap"
    procs = []
    try:
        router = hil_in(hosts["router"], "router", "--listen", "tcp/0.0.0.0:7447")
        procs.append(router)
        assert "listening" in router.stdout.readline()
        recorder = hil_in(hosts["camera"], "record", "--out", str(out), "--connect", f"tcp/{NET}.1.1:7447",
                         "--rig", "chamberA")
        procs.append(recorder)
        assert "recording" in recorder.stdout.readline()
        rig = hil_in(hosts["chamber"], "rig", "run", "--duration", "4", "--connect", f"tcp/{NET}.2.1:7447",
                    "--rig", "chamberA")
        procs.append(rig)
        rig.wait(60)
        time.sleep(1.0)
        recorder.terminate()
        summary = json.loads(recorder.communicate(timeout=30)[0].strip().splitlines()[-1])
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    with out.open("rb") as f:
        reader = make_reader(f)
        counts: dict[str, int] = {}
        for _schema, channel, _msg in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    truth = counts.get("tsat/chamberA/sim/truth/attitude", 0)
    assert truth >= 200, counts  # ~4 s at 100 Hz, through the router from the other host
    assert counts.get("tsat/chamberA/health/rig", 0) >= 2
    assert summary["dropped"] == 0 and summary["written"] == sum(counts.values())
