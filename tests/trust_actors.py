"""The processes of tests/test_bus_trust_netns.py, each run inside one of its network namespaces.

    python tests/trust_actors.py listen ENDPOINT CERTS INSTANCE
        a testbed node ("supervisor") that hears the clock, clock requests, verdicts, operator commands and events;
        prints "ready", then one JSON line per message heard, and its counters when its stdin closes
    python tests/trust_actors.py send ENDPOINT CERTS INSTANCE TAG ROLE:NAME...
        for each ROLE:NAME a node named NAME presenting ROLE's certificate, which puts a Clock, a ClockRequest, a
        ProcedureStatus and an OperatorCommand (marked TAG) and an event (to show its link works), three times
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from pathlib import Path

from bridge import Deployment, Node
from bridge import messages as m


ROLES = ("router", "supervisor", "rig", "em", "session", "dashboard", "vision", "operator",
         "stranger")  # stranger: a certificate of the testbed's CA that names no role


def make_certs(folder: Path, router_ips: tuple[str, ...], roles: tuple[str, ...] = ROLES) -> Path:
    """A CA and one certificate per role (common name = the role; the router's names its addresses), made with
    openssl into `folder` (a test's temporary folder: no private key is ever committed)."""
    folder.mkdir()
    ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]

    def run(*args: str) -> None:
        subprocess.run(["openssl", *args], cwd=folder, check=True, capture_output=True)

    run("req", "-x509", *ec, "-keyout", "ca-key.pem", "-out", "ca.pem", "-days", "1", "-subj", "/CN=tsat-test-ca")
    for role in roles:
        run("req", *ec, "-keyout", f"{role}-key.pem", "-out", f"{role}.csr", "-subj", f"/CN={role}")
        sans = ",".join(f"IP:{ip}" for ip in router_ips) if role == "router" else f"DNS:{role}"
        (folder / f"{role}.ext").write_text(f"subjectAltName={sans}\nbasicConstraints=CA:FALSE\n"
                                            "extendedKeyUsage=serverAuth,clientAuth\n")
        run("x509", "-req", "-in", f"{role}.csr", "-CA", "ca.pem", "-CAkey", "ca-key.pem", "-CAcreateserial",
            "-out", f"{role}.pem", "-days", "1", "-extfile", f"{role}.ext")
    for key in folder.glob("*-key.pem"):
        key.chmod(0o600)
    return folder


def deployment(endpoint: str, certs: str, instance: str, role: str) -> Deployment:
    return Deployment(mode="client", connect=[endpoint], tls=Path(certs), tls_role=role, instance=instance)


def listen(endpoint: str, certs: str, instance: str) -> None:
    node = Node("supervisor", deployment(endpoint, certs, instance, "supervisor"))
    keys = node.keys
    lock = threading.Lock()  # callbacks run on several threads: one whole line each

    def heard(msg: m.Msg, key: str) -> None:
        mark = getattr(msg, "detail", None) or getattr(msg, "operator", None) or getattr(msg, "text", "")
        if isinstance(msg, m.Clock):
            mark = f"t={msg.t:g}"
        elif isinstance(msg, m.ClockRequest):
            mark = f"t_next={msg.t_next:g}"
        with lock:
            print(json.dumps({"key": keys.relative(key), "type": type(msg).__name__, "mark": mark,
                              "node": getattr(msg, "node", "")}), flush=True)

    for key in (keys.clock, keys.clock_request, keys.session("procedure"), keys.session("operator"),
                keys.session("event")):
        node.subscribe(key, heard)
    print("ready", flush=True)
    sys.stdin.read()
    print(json.dumps({"counters": dict(node.counters)}), flush=True)
    node.close()


def send(endpoint: str, certs: str, instance: str, tag: str, who: list[str]) -> None:
    nodes = []
    for item in who:
        role, _, name = item.partition(":")
        nodes.append(Node(name, deployment(endpoint, certs, instance, role), heartbeat_s=60))
    time.sleep(1.0)  # the links up, and the router's routes for the listener's subscriptions
    for _ in range(3):
        for node in nodes:
            t = node.now()
            node.publish(node.keys.clock, m.Clock(t=1e6 if tag == "forged" else 1.0, source="sim", step=1))
            node.publish(node.keys.clock_request, m.ClockRequest(t=0.0, source="sim", node=node.name, t_next=0.0))
            node.publish(node.keys.session("procedure"), m.ProcedureStatus(
                t=t, source="sim", procedure="ad-static", step="done", state="passed", verdict="pass",
                detail=f"{tag} by {node.name}"))
            node.publish(node.keys.session("operator"), m.OperatorCommand(t=t, source="sim", action="stop_procedure",
                                                                          operator=f"{tag} by {node.name}"))
            node.event("info", "link_check", f"{tag} link of {node.name}")
        time.sleep(0.3)
    time.sleep(0.5)
    for node in nodes:
        node.close()


if __name__ == "__main__":
    mode, *rest = sys.argv[1:]
    if mode == "listen":
        listen(*rest)
    else:
        send(rest[0], rest[1], rest[2], rest[3], rest[4:])
