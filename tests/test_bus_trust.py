"""The bus's trust model at the application level (bridge/trust.py), on the embedded loopback default: a testbed node
takes the clock, verdicts and operator commands only from the nodes trusted for them, and the fast clock only from
the participants named at start. (The same forgeries between machines, refused by the router's TLS access control:
tests/test_bus_trust_netns.py.)"""

from __future__ import annotations

import argparse
import subprocess
import threading
import time
from dataclasses import replace

import pytest

from bridge import Deployment, Node, SimClock, SimClockMaster
from bridge import messages as m
from bridge import trust
from bridge.errors import InputError
from bridge.testbed import TestbedConfig
from conftest import linked, put_raw, run_hil, spawn_hil, wait_for
from trust_actors import make_certs


def _steering(node: Node, tag: str) -> list[tuple[str, m.Msg]]:
    t = node.now()
    return [(node.keys.clock, m.Clock(t=1e6 if tag == "forged" else 1.0, source="sim", step=1)),
            (node.keys.session("procedure"), m.ProcedureStatus(t=t, source="sim", procedure="ad-static", step="done",
                                                               state="passed", verdict="pass", detail=tag)),
            (node.keys.session("operator"), m.OperatorCommand(t=t, source="sim", action="stop_procedure",
                                                              operator=tag))]


def test_forged_clock_verdict_and_operator_command_are_refused(deployment: Deployment) -> None:
    dep = replace(deployment, instance="trust-test")
    nodes = {n: Node(n, dep) for n in ("supervisor", "rig", "session", "dashboard", "vision")}
    try:
        sup = nodes["supervisor"]
        got: list[tuple[str, m.Msg]] = []
        events: list[m.SessionEvent] = []
        for key in (sup.keys.clock, sup.keys.session("procedure"), sup.keys.session("operator")):
            sup.subscribe(key, lambda msg, k: got.append((k, msg)))
        nodes["rig"].subscribe(sup.keys.session("event"), lambda e, _k: events.append(e), m.SessionEvent)
        steering = [key for key, _msg in _steering(sup, "")]
        for name in ("vision", "rig", "session", "dashboard"):
            linked(nodes[name], *steering)
        linked(sup, sup.keys.session("event"))
        forger = nodes["vision"]  # a real testbed node, of this instance, trusted for none of these keys
        for key, msg in _steering(forger, "forged"):
            forger.publish(key, msg)
            put_raw(forger, key, m.encode(msg))  # a bare Zenoh put: no sender at all
        for (key, msg), sender in zip(_steering(sup, "genuine"), ("rig", "session", "dashboard")):
            nodes[sender].publish(key, msg)
        wait_for(lambda: len(got) >= 3, timeout=15)
        wait_for(lambda: sup.counters["sender_refused"] >= 6, timeout=15)
        time.sleep(0.3)
        kinds = {type(msg).__name__: msg for _k, msg in got}
        assert len(got) == 3 and set(kinds) == {"Clock", "OperatorCommand", "ProcedureStatus"}
        assert kinds["Clock"].t == 1.0 and kinds["ProcedureStatus"].detail == "genuine"
        assert kinds["OperatorCommand"].operator == "genuine"
        assert sup.counters["sender_refused"] == 6
        refused = wait_for(lambda: [e for e in events if e.kind == "sender_refused" and e.node == "supervisor"])
        assert any("from vision refused" in e.text for e in refused), [e.text for e in refused]
    finally:
        for n in nodes.values():
            n.close()


def test_only_declared_participants_take_part_in_the_fast_clock(make_node) -> None:
    """A ghost asking the clock to wait for it (the issue's frozen clock) is refused: the master steps on for the
    one participant the supervisor named, and says so."""
    rig = make_node("rig")
    master = SimClockMaster(rig, participants=["em"])
    ghost, em = make_node("ghost"), make_node("em")
    for _ in range(3):  # it asks to be waited for at t = 0.05, before the em's first instant
        ghost.publish(ghost.keys.clock_request, m.ClockRequest(t=0.0, source="sim", node="ghost", t_next=0.05))
        time.sleep(0.1)
    seen: list[float] = []

    def follower() -> None:
        clock = SimClock(em)
        for t in (0.5, 1.0):
            assert clock.wait_until(t)
            seen.append(clock.now())

    th = threading.Thread(target=follower)
    th.start()
    for i in range(1, 101):
        assert master.wait_until(round(0.01 * i, 9))
    th.join(10)
    master.stop()
    assert [round(x, 6) for x in seen] == [0.5, 1.0]
    assert rig.counters["sender_refused"] >= 3


def test_the_access_control_names_every_trusted_key() -> None:
    """The router's rules come from the same table the nodes check: deny by default, and on each trusted key a
    deny for every role not trusted there (the router itself only relays)."""
    acl = trust.access_control()
    assert acl["enabled"] and acl["default_permission"] == "deny"
    subjects = {s["id"]: set(s["cert_common_names"]) for s in acl["subjects"]}
    rules = {r["id"]: r for r in acl["rules"]}
    for rel, (_names, roles) in trust.TRUSTED.items():
        tag = rel.replace("/", "-")
        assert rules[f"only-{tag}"]["key_exprs"] == [f"tsat/*/{rel}"]
        assert subjects[f"not-{tag}"] == set(trust.ROLES) - set(roles) - {trust.ROUTER}
    assert subjects["not-clock"] >= {"vision", "em", "session", "dashboard", "operator"}


def test_hil_up_with_tls_joins_every_node_by_its_role_certificate(tmp_path, endpoint: str) -> None:
    """`hil up --tls DIR` on a TLS router: the supervisor and each node it starts present their own role's
    certificate (here on loopback; between machines: tests/test_bus_trust_netns.py)."""
    certs = make_certs(tmp_path / "certs", ("127.0.0.1",))
    tls = endpoint.replace("tcp/", "tls/")
    (tmp_path / "lab.toml").write_text(f'[zenoh]\nmode = "client"\nconnect = ["{tls}"]\n'
                                       '[nodes]\nrun = ["session"]\n[recorder]\nenabled = false\ndir = "rec"\n')
    router = spawn_hil("router", "--listen", tls, "--tls", str(certs))
    assert "listening" in router.stdout.readline(), router.stderr.read()
    said: list[str] = []  # drained, so a router that logs a lot never blocks on a full pipe
    threading.Thread(target=lambda: said.extend(router.stderr), daemon=True).start()
    seen: set[str] = set()
    with Node("watch", Deployment(mode="client", connect=[tls], tls=certs)) as watch:  # the operator's certificate
        watch.subscribe(watch.keys.health("*"), lambda h, _k: seen.add(h.node), m.NodeHealth)
        up = spawn_hil("up", "--config", str(tmp_path / "lab.toml"), "--tls", str(certs), "--duration", "60")
        wait_for(lambda: {"supervisor", "session"} <= seen, timeout=60)
        up.terminate()
        assert up.wait(30) == 0, up.stderr.read()[-2000:]
    router.terminate()
    try:
        router.wait(10)
    except subprocess.TimeoutExpired:
        raise AssertionError("hil router still running 10 s after SIGTERM; it said:\n" + "".join(said[-40:])) from None
    assert router.returncode == 0, "".join(said[-40:])


def test_tls_inputs_are_checked_in_one_line(tmp_path) -> None:
    """A missing certificate, a plain endpoint beside TLS, a private key others can read: refused before any link,
    naming the input and the fix; a testbed config's `[zenoh] tls` is a folder beside the file."""
    certs = make_certs(tmp_path / "certs", ("127.0.0.1",), roles=("router",))
    out = run_hil("router", "--listen", "tls/127.0.0.1:0", "--tls", str(tmp_path / "nowhere"))
    assert out.returncode == 2 and "Traceback" not in out.stderr and "ca.pem" in out.stderr, out.stderr
    router = Deployment(mode="router", listen=["tcp/127.0.0.1:0"], tls=certs, tls_role="router")
    with pytest.raises(InputError, match="not a TLS endpoint"):
        router.zenoh_config()
    (certs / "router-key.pem").chmod(0o644)
    with pytest.raises(InputError, match="chmod 600"):
        replace(router, listen=["tls/127.0.0.1:0"]).zenoh_config()
    with pytest.raises(InputError, match="meeting point"):
        Deployment(tls=certs).zenoh_config()
    dep = Deployment.from_args(argparse.Namespace(name="rig", tls=str(certs), connect=["tls/h:7447"]))
    assert dep.tls_role == "rig" and dep.to_args()[-2:] == ["--tls", str(certs)]
    cfg = TestbedConfig.from_dict({"zenoh": {"mode": "client", "tls": "certs"}}, tmp_path / "lab.toml")
    assert cfg.deployment.tls == tmp_path / "certs"
