"""The multi-machine trust model between machines: network namespaces made by this test (a router host joined by
veth pairs to a testbed host and to a forger's host), mutual TLS with a certificate per node role from a CA made
here with openssl (`--tls`), and the router enforcing the testbed's access control (bridge/trust.py). A forged
Clock, verdict (ProcedureStatus), operator command and clock request from a machine without the role's
certificate never reach the testbed; each trusted role's own gets through, and so does everything else the forger
says (its link works: what is refused is refused by the access control). Skips, with the reason, only where the
host forbids namespaces or lacks openssl."""

from __future__ import annotations

import json
import shutil
import subprocess
import uuid
from pathlib import Path

import pytest

from conftest import ROOT
from netns import in_ns, namespaces
from trust_actors import make_certs

NET = "10.232"  # only ever configured inside this test's own namespaces, so nothing leaves the machine


@pytest.fixture
def hosts():
    if shutil.which("openssl") is None:
        pytest.skip("openssl is not installed (it makes the test's CA and certificates)")
    with namespaces(NET, "router", ("testbed", "forger")) as names:
        yield names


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
