"""Several machines: network namespaces made by this test (one router host, two node hosts joined to it by veth
pairs), the rig on one host and the recorder on the other, both Zenoh clients of the router; the session recorded
across them holds the rig's messages. Skips, with the reason, only where the host forbids namespaces."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest
from mcap.reader import make_reader

from conftest import ROOT

NET = "10.231"  # only ever configured inside this test's own namespaces, so nothing leaves the machine


def sh(*cmd: str) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True)


@pytest.fixture
def hosts():
    if shutil.which("ip") is None:
        pytest.skip("iproute2 (ip) is not installed")
    tag = uuid.uuid4().hex[:6]
    names = {"router": f"hilr{tag}", "camera": f"hilc{tag}", "chamber": f"hilm{tag}"}
    probe = sh("ip", "netns", "add", names["router"])
    if probe.returncode != 0:
        pytest.skip(f"this host forbids network namespaces: {probe.stderr.strip()}")
    made = [names["router"]]
    try:
        sh("ip", "netns", "exec", names["router"], "ip", "link", "set", "lo", "up")
        for i, host in enumerate(("camera", "chamber"), start=1):
            ns = names[host]
            assert sh("ip", "netns", "add", ns).returncode == 0
            made.append(ns)
            a, b = f"vr{i}{tag}", f"vh{i}{tag}"
            for cmd in (["ip", "link", "add", a, "type", "veth", "peer", "name", b],
                        ["ip", "link", "set", a, "netns", names["router"]],
                        ["ip", "link", "set", b, "netns", ns],
                        ["ip", "-n", names["router"], "addr", "add", f"{NET}.{i}.1/24", "dev", a],
                        ["ip", "-n", ns, "addr", "add", f"{NET}.{i}.2/24", "dev", b],
                        ["ip", "-n", names["router"], "link", "set", a, "up"],
                        ["ip", "-n", ns, "link", "set", b, "up"],
                        ["ip", "-n", ns, "link", "set", "lo", "up"]):
                r = sh(*cmd)
                assert r.returncode == 0, f"{' '.join(cmd)}: {r.stderr}"
        yield names
    finally:
        for ns in made:
            sh("ip", "netns", "del", ns)


def in_ns(ns: str, *hil_args: str, **kw) -> subprocess.Popen:
    argv = ["ip", "netns", "exec", ns, sys.executable, "-m", "bridge.cli", *hil_args]
    return subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"}, **kw)


def test_session_recorded_across_hosts(hosts, tmp_path: Path) -> None:
    out = tmp_path / "multi.mcap"
    procs = []
    try:
        router = in_ns(hosts["router"], "router", "--listen", "tcp/0.0.0.0:7447")
        procs.append(router)
        assert "listening" in router.stdout.readline()
        recorder = in_ns(hosts["camera"], "record", "--out", str(out), "--connect", f"tcp/{NET}.1.1:7447",
                         "--rig", "chamberA")
        procs.append(recorder)
        assert "recording" in recorder.stdout.readline()
        rig = in_ns(hosts["chamber"], "rig", "run", "--duration", "4", "--connect", f"tcp/{NET}.2.1:7447",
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
