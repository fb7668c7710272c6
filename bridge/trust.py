"""Who may say what on the bus: the testbed's trust model in one table, enforced twice.

Most of the bus is data any testbed node may publish (a second camera, a replay). Four keys steer a run, and on
those a forged message is an attack, not a glitch (issue 19: one forged `ProcedureStatus` ended a 60 s run with
`verdict: pass`; one `Clock` at t = 1e6 was followed by every node; one `ClockRequest` from a ghost froze the fast
clock):

| key (under tsat/<rig>/) | message | node names accepted | certificate roles the router lets put there |
|---|---|---|---|
| clock | Clock | rig (the clock master) | rig |
| clock/request | ClockRequest | the fast clock's participants | em, session |
| session/procedure | ProcedureStatus, verdicts | session (the session manager), run-* (`hil run --connect`) | session, operator |
| session/operator | OperatorCommand | dashboard, supervisor (`hil demo/up/run`), operator (the CLI) | dashboard, supervisor, operator |

1. In every node of a testbed instance (`Node`, which has its instance id from the supervisor), a message on one of
   these keys whose sender (the attachment's publisher name, the one sender identity a Zenoh receiver is handed)
   is not in the table is refused, counted in `sender_refused` and reported as an event. A message with no
   sender at all (a bare Zenoh client) is refused the same way. The fast clock's master narrows `clock/request`
   to the participants the supervisor named at start (`--participants`), and a ClockRequest must name its sender.
2. With TLS (`--tls DIR`, `[zenoh] tls`), names are bound to certificates: every link is mutual TLS under the
   testbed's CA, each node presents the certificate of its role (the common name is the node name: rig, em, ...;
   `operator` for the operator's own tools), and the router (and any peer) enforces the Zenoh access control below:
   deny by default, every role may use `tsat/**`, and on the four keys only the roles above may put. A machine
   whose certificate names another role (or no certificate of this CA) cannot forge them: the router drops the
   put before any node sees it. On the embedded default (loopback only) there is no TLS: every local process is
   trusted by the operating system's user boundary, and the check of point 1 still refuses strangers and ghosts.

Certificates: `DIR/ca.pem`, and for each role `DIR/<role>.pem` with its key `DIR/<role>-key.pem` (mode 0600).
"""

from __future__ import annotations

import fnmatch
import os
import stat
from pathlib import Path
from typing import Any

from bridge.errors import InputError

CLOCK_MASTER = "rig"
PARTICIPANTS = ("em", "session")  # the fast clock's participants in a supervised testbed (TestbedConfig.specs)
OPERATOR = "operator"  # the certificate role of the operator's own `hil` tools (echo, list, run --connect)
ROUTER = "router"
ROLES = (ROUTER, "supervisor", "rig", "em", "link", "vision", "route", "record", "session", "dashboard", "foxglove",
         OPERATOR)

# key under tsat/<rig>/ -> (node names a testbed node accepts there, certificate roles the router lets put there)
TRUSTED: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "clock": ((CLOCK_MASTER,), (CLOCK_MASTER,)),
    "clock/request": (PARTICIPANTS, PARTICIPANTS),
    "session/procedure": (("session", "run-*"), ("session", OPERATOR)),
    "session/operator": (("dashboard", "supervisor", OPERATOR), ("dashboard", "supervisor", OPERATOR)),
}
_EVERY_MESSAGE = ["put", "delete", "declare_subscriber", "query", "declare_queryable", "reply", "liveliness_token",
                  "declare_liveliness_subscriber", "liveliness_query"]


def senders(root: str) -> dict[str, tuple[str, ...]]:
    """Absolute key (`root`: the rig's `tsat/<rig>/`) -> the node names (fnmatch patterns) whose messages a testbed
    node accepts on it."""
    return {f"{root}{rel}": names for rel, (names, _roles) in TRUSTED.items()}


def accepted(publisher: str, names: tuple[str, ...], msg: object) -> bool:
    """Whether a message from `publisher` may be taken on a key that only `names` may publish. A message that
    names its node (ClockRequest) must name its sender: a participant cannot ask for another."""
    if not publisher or not any(fnmatch.fnmatchcase(publisher, n) for n in names):
        return False
    return getattr(msg, "node", publisher) == publisher


def access_control() -> dict[str, Any]:
    """The Zenoh `access_control` block a TLS testbed's router (and any peer) enforces: deny by default; the
    testbed's roles may do everything on tsat/**, except put (or delete) on a trusted key they are not named for.
    Zenoh matches subjects by the certificate's common name; a deny wins over an allow."""
    rules = [{"id": "testbed", "permission": "allow", "flows": ["ingress", "egress"], "messages": _EVERY_MESSAGE,
              "key_exprs": ["tsat/**"]}]
    subjects = [{"id": "roles", "cert_common_names": list(ROLES)}]
    policies = [{"rules": ["testbed"], "subjects": ["roles"]}]
    for rel, (_names, roles) in TRUSTED.items():
        tag = rel.replace("/", "-")
        others = [r for r in ROLES if r not in roles and r != ROUTER]  # the router only relays what it let in
        rules.append({"id": f"only-{tag}", "permission": "deny", "flows": ["ingress"], "messages": ["put", "delete"],
                      "key_exprs": [f"tsat/*/{rel}"]})
        subjects.append({"id": f"not-{tag}", "cert_common_names": others})
        policies.append({"rules": [f"only-{tag}"], "subjects": [f"not-{tag}"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def tls_files(folder: Path, role: str) -> dict[str, Any]:
    """The Zenoh `transport/link/tls` block for `role` (mutual TLS, this role's certificate both ways). Every file
    must exist and a private key must be readable by its owner only."""
    ca, cert, key = folder / "ca.pem", folder / f"{role}.pem", folder / f"{role}-key.pem"
    for f in (ca, cert, key):
        if not f.is_file():
            raise InputError(f"--tls {folder}", f"no {f.name} (this node's role is {role})",
                             f"give a folder with ca.pem, {role}.pem and {role}-key.pem (bridge/README.md, Trust)")
    if stat.S_IMODE(os.stat(key).st_mode) & 0o077:
        raise InputError(f"--tls {folder}", f"{key.name} is readable by other users",
                         f"chmod 600 {key}")
    return {"root_ca_certificate": str(ca), "listen_certificate": str(cert), "listen_private_key": str(key),
            "connect_certificate": str(cert), "connect_private_key": str(key), "enable_mtls": True}


def role_of(name: str) -> str:
    """The certificate role a node named `name` presents: its own name if that is a role, else the operator's."""
    return name if name in ROLES else OPERATOR
