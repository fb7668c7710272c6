"""The multi-machine trust model between machines: network namespaces made by this test (a router host joined by
veth pairs to a testbed host and to a forger's host), mutual TLS with a certificate per node role from a CA made
here with openssl (`--tls`), and the router enforcing the testbed's access control (bridge/trust.py). A forged
Clock, verdict (ProcedureStatus), operator command and clock request from a machine without the role's
certificate never reach the testbed; each trusted role's own gets through, and so does everything else the forger
says (its link works: what is refused is refused by the access control). Skips, with the reason, only where the
host forbids namespaces or lacks openssl."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import uuid
from pathlib import Path

import pytest

from conftest import ROOT
from trust_actors import make_certs

NET = "10.232"  # only ever configured inside this test's own namespaces, so nothing leaves the machine


def sh(*cmd: str) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True)


@pytest.fixture
def hosts():
    if shutil.which("ip") is None or shutil.which("openssl") is None:
        pytest.skip("iproute2 (ip) or openssl is not installed")
    tag = uuid.uuid4().hex[:6]
    names = {"router": f"htr{tag}", "testbed": f"htt{tag}", "forger": f"htf{tag}"}
    probe = sh("ip", "netns", "add", names["router"])
    if probe.returncode != 0:
        pytest.skip(f"this host forbids network namespaces: {probe.stderr.strip()}")
    made = [names["router"]]
    try:
        sh("ip", "netns", "exec", names["router"], "ip", "link", "set", "lo", "up")
        for i, host in enumerate(("testbed", "forger"), start=1):
            ns = names[host]
            assert sh("ip", "netns", "add", ns).returncode == 0
            made.append(ns)
            a, b = f"tr{i}{tag}", f"th{i}{tag}"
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
        for ns in made:  # the veth pairs go with their namespaces
            sh("ip", "netns", "del", ns)


def in_ns(ns: str, *argv: str, stdin=None) -> subprocess.Popen:
    return subprocess.Popen(["ip", "netns", "exec", ns, sys.executable, *argv], cwd=ROOT, stdin=stdin,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1", "PYTHONPATH": str(ROOT)})


def test_forgeries_from_an_unauthorised_machine_are_refused(hosts, tmp_path: Path) -> None:
    certs = make_certs(tmp_path / "certs", (f"{NET}.1.1", f"{NET}.2.1"))
    actors = str(ROOT / "tests" / "trust_actors.py")
    instance = uuid.uuid4().hex[:12]
    procs: list[subprocess.Popen] = []
    try:
        router = in_ns(hosts["router"], "-m", "bridge.cli", "router", "--listen", "tls/0.0.0.0:7447",
                       "--tls", str(certs))
        procs.append(router)
        assert "listening" in router.stdout.readline(), router.stderr.read()
        listener = in_ns(hosts["testbed"], actors, "listen", f"tls/{NET}.1.1:7447", str(certs), instance,
                         stdin=subprocess.PIPE)
        procs.append(listener)
        assert listener.stdout.readline().strip() == "ready", listener.stderr.read()
        # On the testbed's machine each trusted role with its own certificate puts all four (only its own key
        # may pass); on the forger's, the vision node's certificate under its own name and under the clock
        # master's, and a certificate of this CA that names no role.
        genuine = in_ns(hosts["testbed"], actors, "send", f"tls/{NET}.1.1:7447", str(certs), instance, "genuine",
                        "rig:rig", "em:em", "session:session", "dashboard:dashboard")
        forger = in_ns(hosts["forger"], actors, "send", f"tls/{NET}.2.1:7447", str(certs), instance, "forged",
                       "vision:vision", "vision:rig", "stranger:session")
        procs += [genuine, forger]
        for p in (genuine, forger):
            assert p.wait(90) == 0, p.stderr.read()[-2000:]
        # A machine with no certificate of this CA is not let in at all.
        plain = in_ns(hosts["forger"], "-m", "bridge.cli", "echo", "clock", "--once", "--timeout", "2",
                      "--connect", f"tls/{NET}.2.1:7447")
        procs.append(plain)
        assert plain.wait(60) != 0
        out = listener.communicate("", timeout=30)[0]
        lines = [json.loads(line) for line in out.splitlines() if line.strip()]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    counters, heard = lines[-1]["counters"], lines[:-1]
    steering = {(x["type"], x["node"] if x["type"] == "ClockRequest" else x["mark"]) for x in heard
                if x["type"] != "SessionEvent"}
    events = {x["mark"] for x in heard if x["type"] == "SessionEvent"}
    # On the four keys, each trusted role's own message and nothing else: no forgery (no Clock at t = 1e6), and no
    # role's message on another role's key (the rig's verdict, the session manager's operator command).
    assert steering == {("Clock", "t=1"), ("ClockRequest", "em"), ("ClockRequest", "session"),
                        ("ProcedureStatus", "genuine by session"), ("OperatorCommand", "genuine by dashboard")}, heard
    # The forger's link worked (its events arrived, whichever name it gave); the roleless certificate got nothing.
    assert {"forged link of vision", "forged link of rig"} <= events and "forged link of session" not in events
    # The router dropped the forgeries before any node saw them: nothing was left for the nodes' own check.
    assert counters.get("sender_refused", 0) == 0, counters
