"""Zenoh session set-up for the three deployments of the testbed.

- embedded (the default): every node is a Zenoh peer on loopback. The first node to start binds the rendezvous
  endpoint (tcp/127.0.0.1:7447 unless told otherwise); later ones listen on a free loopback port and connect to it,
  and gossip then links every peer to every other, so the first one may exit without cutting the rest apart.
- router: `hil router --listen tcp/0.0.0.0:7447`, a Python session in router mode (no separate zenohd binary).
- client: `--connect tcp/HOST:7447` on any `hil` command joins a router elsewhere.

Multicast scouting is always off: the testbed never talks to an address it was not given. A Zenoh JSON5 file
(`--zenoh-config`) is loaded first, so TLS, access control and anything else Zenoh supports pass straight through;
the explicit options above then override it. A file never widens listening beyond what it says: one that names no
`listen.endpoints` of its own (Zenoh's default would bind every interface) listens on loopback only. To listen on
every interface, say so in the file (`listen: { endpoints: ["tcp/[::]:7447"] }`) or with `--listen`.

`--tls DIR` (a multi-machine testbed): every link is mutual TLS under the testbed's CA with this node's role
certificate, every endpoint must be `tls/`, and a router or peer enforces the testbed's access control
(bridge/trust.py: who may publish the clock, verdicts and operator commands).

Every option Zenoh rejects (an endpoint, a config file) is an InputError naming that option.
"""

from __future__ import annotations

import argparse
import json
import logging
import socket
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import zenoh

from bridge import trust
from bridge.errors import InputError, zenoh_text

log = logging.getLogger(__name__)

Mode = Literal["peer", "client", "router"]
EMBEDDED_ENDPOINT = "tcp/127.0.0.1:7447"
MAX_SKEW_S = 1.0  # a testbed node refuses a message whose `t` is further than this from its clock
_DEFAULT_LISTEN = zenoh.Config().get_json("listen/endpoints")


@dataclass
class Deployment:
    """How a node joins the bus. `Deployment()` is the embedded default."""

    mode: Mode = "peer"
    connect: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=list)
    config_file: Path | None = None
    rendezvous: str = EMBEDDED_ENDPOINT
    may_host: bool = True  # False for onlookers (`hil echo`, `hil list`): they must never hold the meeting point
    instance: str = ""  # the testbed instance this node belongs to ("" for a standalone tool: it accepts any)
    max_skew_s: float = MAX_SKEW_S
    tls: Path | None = None  # mutual TLS and access control with the certificates in this folder (bridge/trust.py)
    tls_role: str = trust.OPERATOR  # whose certificate this process presents (a node's name; see trust.role_of)

    @property
    def embedded(self) -> bool:
        return (self.mode == "peer" and not self.connect and not self.listen and self.config_file is None
                and self.tls is None)

    def _file_config(self) -> zenoh.Config:
        if self.config_file is None:
            return zenoh.Config()
        if not self.config_file.is_file():
            raise InputError(f"--zenoh-config {self.config_file}", "no such file",
                             "give a Zenoh JSON5 config (see bridge/zenoh.example.json5)")
        try:
            return zenoh.Config.from_file(str(self.config_file))
        except zenoh.ZError as exc:
            raise InputError(f"--zenoh-config {self.config_file}", f"not a valid Zenoh config: {zenoh_text(exc)}",
                             "fix the file (JSON5, Zenoh's config keys)") from None

    def zenoh_config(self, listen: list[str] | None = None, connect: list[str] | None = None) -> zenoh.Config:
        """The zenoh.Config of this deployment (optionally with explicit endpoints, used by the embedded fallback)."""
        conf = self._file_config()
        conf.insert_json5("mode", json.dumps(self.mode))
        conf.insert_json5("scouting/multicast/enabled", "false")
        listen = self.listen if listen is None else listen
        connect = self.connect if connect is None else connect
        # A peer or router with no listen endpoint of its own would bind every interface (Zenoh's default, which is
        # what a file that says nothing about listening reads back as): keep it on loopback.
        says_nothing = conf.get_json("listen/endpoints") == _DEFAULT_LISTEN
        if listen or (self.mode != "client" and says_nothing):
            self._insert(conf, "listen/endpoints", listen or [f"{'tls' if self.tls else 'tcp'}/127.0.0.1:0"],
                         "--listen")
        if connect:
            self._insert(conf, "connect/endpoints", connect, "--connect")
        if self.tls is not None:
            self._secure(conf)
        return conf

    def _secure(self, conf: zenoh.Config) -> None:
        """Mutual TLS with this role's certificate on every link, and the testbed's access control wherever
        links are accepted (a router, a peer). A plain `tcp/` endpoint beside them would be a way round both."""
        if self.mode == "peer" and not self.connect and not self.listen:
            raise InputError(f"--tls {self.tls}", "a TLS node needs a meeting point (the embedded loopback "
                             "rendezvous is plain TCP)", "give --connect tls/ROUTER:7447 (a `hil router --tls`)")
        for option, key in (("--listen", "listen/endpoints"), ("--connect", "connect/endpoints")):
            if option == "--listen" and self.mode == "client":
                continue  # a client accepts no links
            endpoints = json.loads(conf.get_json(key))
            if isinstance(endpoints, dict):  # Zenoh's per-mode form
                endpoints = endpoints.get(self.mode) or []
            plain = [e for e in endpoints if not str(e).startswith("tls/")]
            if plain:
                raise InputError(f"{option} {' '.join(map(str, plain))}", "not a TLS endpoint, and --tls is given",
                                 "give tls/HOST:PORT endpoints")
        conf.insert_json5("transport/link/tls", json.dumps(trust.tls_files(self.tls, self.tls_role)))
        if self.mode != "client":
            conf.insert_json5("access_control", json.dumps(trust.access_control()))

    @staticmethod
    def _insert(conf: zenoh.Config, key: str, endpoints: list[str], option: str) -> None:
        try:
            conf.insert_json5(key, json.dumps(endpoints))
        except zenoh.ZError as exc:
            raise InputError(f"{option} {' '.join(endpoints)}", zenoh_text(exc),
                             "give an endpoint like tcp/127.0.0.1:7447") from None

    def open(self) -> zenoh.Session:
        """Open a Zenoh session for this deployment."""
        if not self.embedded:
            return self._open(self.zenoh_config(), "the bus options (--connect, --listen, --zenoh-config)")
        what, fix = f"--rendezvous {self.rendezvous}", "give a loopback endpoint like tcp/127.0.0.1:7447"
        try:
            if self.may_host:
                try:
                    return zenoh.open(self.zenoh_config(listen=[self.rendezvous]))
                except zenoh.ZError as exc:
                    if "in use" not in str(exc):
                        raise InputError(what, zenoh_text(exc), fix) from None
            return self._open(self.zenoh_config(listen=["tcp/127.0.0.1:0"], connect=[self.rendezvous]), what)
        except InputError as exc:
            raise InputError(what, exc.problem, fix) from None

    @staticmethod
    def _open(conf: zenoh.Config, what: str) -> zenoh.Session:
        try:
            return zenoh.open(conf)
        except zenoh.ZError as exc:
            raise InputError(what, f"Zenoh cannot open a session: {zenoh_text(exc)}",
                             "check the endpoints, and the files a TLS config names") from None

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> "Deployment":
        """Build from the common `hil` options (see add_arguments)."""
        connect = list(getattr(args, "connect", None) or [])
        listen = list(getattr(args, "listen", None) or [])
        mode = getattr(args, "mode", None) or ("client" if connect and not listen else "peer")
        cfg = getattr(args, "zenoh_config", None)
        rendezvous = getattr(args, "rendezvous", None) or EMBEDDED_ENDPOINT
        tls = getattr(args, "tls", None)
        return cls(mode=mode, connect=connect, listen=listen, config_file=Path(cfg) if cfg else None,
                   rendezvous=rendezvous, instance=getattr(args, "instance", None) or "",
                   max_skew_s=getattr(args, "max_skew_s", None) or MAX_SKEW_S, tls=Path(tls) if tls else None,
                   tls_role=trust.role_of(getattr(args, "name", None) or trust.OPERATOR))

    def to_args(self) -> list[str]:
        """The command-line options that reproduce this deployment in a child process."""
        out = ["--mode", self.mode]
        for e in self.connect:
            out += ["--connect", e]
        for e in self.listen:
            out += ["--listen", e]
        if self.config_file:
            out += ["--zenoh-config", str(self.config_file)]
        if self.rendezvous != EMBEDDED_ENDPOINT:
            out += ["--rendezvous", self.rendezvous]
        if self.instance:
            out += ["--instance", self.instance]
        if self.max_skew_s != MAX_SKEW_S:
            out += ["--max-skew-s", str(self.max_skew_s)]
        if self.tls:  # each child presents the certificate of its own name (its --name)
            out += ["--tls", str(self.tls)]
        return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options every `hil` command takes to choose its deployment and rig."""
    g = parser.add_argument_group("bus")
    g.add_argument("--rig", default="rig1", help="rig id: the key space tsat/<rig>/** (default rig1)")
    g.add_argument("--connect", action="append", metavar="ENDPOINT",
                   help="join a router, e.g. tcp/HOST:7447 (client mode unless --mode says otherwise)")
    g.add_argument("--listen", action="append", metavar="ENDPOINT", help="listen on ENDPOINT, e.g. tcp/127.0.0.1:0")
    g.add_argument("--mode", choices=("peer", "client", "router"), help="Zenoh mode (default peer, client with --connect)")
    g.add_argument("--zenoh-config", metavar="FILE.json5", help="a Zenoh JSON5 config (any Zenoh option; TLS with the testbed's access control: --tls)")
    g.add_argument("--rendezvous", metavar="ENDPOINT",
                   help=f"embedded mode's loopback meeting point (default {EMBEDDED_ENDPOINT})")
    g.add_argument("--instance", metavar="ID", help="testbed instance id (the supervisor gives one to each node it "
                                                      "starts; messages of another instance are refused)")
    g.add_argument("--tls", metavar="DIR", help="mutual TLS and the testbed's access control, with DIR/ca.pem and "
                                                "this node's DIR/<name>.pem, DIR/<name>-key.pem (multi-machine)")
    g.add_argument("--max-skew-s", type=float, metavar="S",
                   help=f"a testbed node refuses a message stamped further than S from its clock "
                        f"(default {MAX_SKEW_S:g})")


def free_loopback_port() -> int:
    """A TCP port on 127.0.0.1 free right now (tests and the supervisor use it for a private rendezvous)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
