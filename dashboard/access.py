"""Who may command the testbed from the page, and the one gate every command passes.

viser has no authentication and by default listens on every address, so the dashboard sets both itself:
- it binds 127.0.0.1 unless told otherwise;
- when it listens on any non-loopback address (or is given a token anyway) every control needs the operator token:
  a page signs in by typing it, and a page that has not signed in sees everything but each command it tries is
  refused, counted and logged. Without a token such a dashboard makes one up, never starting open.
The check is on the server, per viser client, so nothing a browser sends can skip it.

The token never appears on a command line (any local user can read another's argv) or in a log: it comes from
`--token-file` (a file only its owner may read) or the environment (HIL_DASHBOARD_TOKEN, how `hil up` hands it to
its dashboard), and a made-up one is written to a new 0600 file whose path, not the token, is printed.

Every command, sent or refused, becomes a SessionEvent naming who sent it (the operator name the page gave and its
viser client id), and so lands in the recording. A hazardous one (bridge/hazards.toml) is held until the page's
operator confirms it (controls.py asks), and once sent is logged a second time as `hazardous_command`.
"""

from __future__ import annotations

import hmac
import ipaddress
import os
import secrets
import stat
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import msgspec

from bridge import messages as m
from bridge.errors import InputError
from bridge.hazards import Hazard, Hazards, describe, log_sent
from bridge.node import Node
from bridge.routing import CHANNELS

TOKEN_ENV = "HIL_DASHBOARD_TOKEN"
MODES = ("auto", "hw", "sim")  # a channel's source selection (bridge.routing)


def given_token(token_file: str | None) -> str | None:
    """The operator token from `token_file` (which no one but its owner may read) or the environment, or None."""
    if token_file is None:
        return os.environ.get(TOKEN_ENV) or None
    path = Path(token_file)
    if path.is_dir():
        raise InputError(f"--token-file {path}", "is a folder", "give the file holding the token")
    mode = path.stat().st_mode  # a missing file: the OSError is mapped to one line by hil
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise InputError(f"--token-file {path}", f"others may read it (mode {stat.S_IMODE(mode):o})",
                         f"chmod 600 {path}")
    token = path.read_text().strip()
    if len(token) < 8:
        raise InputError(f"--token-file {path}", "holds no token of at least 8 characters", "write one into it")
    return token


def save_token(token: str) -> Path:
    """A made-up token in a new file only this user may read (mkstemp creates it 0600); its path is what is shown."""
    fd, name = tempfile.mkstemp(prefix="hil-dashboard-", suffix=".token")
    with os.fdopen(fd, "w") as f:
        f.write(token + "\n")
    return Path(name)


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a host name: it may resolve to anything, so treat it as beyond loopback


class Access:
    """The operator token and which viser clients have signed in with it."""

    def __init__(self, host: str, token: str | None) -> None:
        self.required = token is not None or not is_loopback(host)
        self.token = token if token is not None else (secrets.token_urlsafe(12) if self.required else None)
        self._operators: dict[int, str] = {}
        self._lock = threading.Lock()

    def sign_in(self, client_id: int, name: str, token: str) -> bool:
        ok = self.token is not None and hmac.compare_digest(token.encode(), self.token.encode())
        if ok:
            with self._lock:
                self._operators[client_id] = name or "operator"
        return ok

    def forget(self, client_id: int) -> None:
        with self._lock:
            self._operators.pop(client_id, None)

    def operator(self, client_id: int, name: str) -> str | None:
        """`name (client N)` if that client may command, else None."""
        if self.required:
            with self._lock:
                signed = self._operators.get(client_id)
            if signed is None:
                return None
            name = signed
        return f"{name or 'operator'} (client {client_id})"


@dataclass(frozen=True)
class Outcome:
    """Whether a command went out, and if not why (for the page's notice). A hazardous command is held back until
    the operator confirms it: `hazard` names it, `command` is what was asked (the command and its arguments) and
    `confirm()` sends that very message, stamped anew."""

    sent: bool
    reason: str = ""
    hazard: Hazard | None = None
    what: str = ""     # the command as the page labels it (`start_procedure rate-nulling`)
    command: str = ""  # the message and its arguments (bridge.hazards.describe)
    confirm: Callable[[], "Outcome"] | None = None

    def __bool__(self) -> bool:
        return self.sent


class Commander:
    """Publishes operator commands on the bus, each through Access and each logged as a SessionEvent; a hazardous
    one (bridge/hazards.toml) only once the operator has confirmed it, and then logged as `hazardous_command`."""

    def __init__(self, node: Node, access: Access, now: Callable[[], float], hazards: Hazards | None = None) -> None:
        self.node, self.access, self.now = node, access, now
        self.hazards = hazards or Hazards.load()

    def send(self, client_id: int, name: str, what: str, key: str,
             build: Callable[[float, str], m.Msg], confirmed: bool = False) -> "Outcome":
        """Publish `build(t, operator)` on `key` if the client may command and every value is within its declared
        range (bridge.messages); log it either way. The outcome is falsy, with the reason, when refused, and when
        the command is hazardous and not `confirmed` (then nothing is sent and `confirm` sends it)."""
        who = self.access.operator(client_id, name)
        if who is None:
            self.node.count("commands_refused")
            self.node.event("warning", "command_refused",
                            f"refused {what} from client {client_id} ({name or 'no name'}): no operator token",
                            client=client_id, command=what)
            return Outcome(False, "sign in with the operator token first.")
        msg = build(self.now(), who)
        try:
            m.encode(msg)
        except m.InvalidMessage as exc:
            self.node.count("commands_refused")
            self.node.event("warning", "command_refused", f"refused {what} from {who}: {exc}", client=client_id,
                            command=what)
            return Outcome(False, f"a value is out of range: {exc}")
        hazard = self.hazards.hazard(msg)
        if hazard is not None and not confirmed:
            self.node.count("hazardous_asked")
            return Outcome(False, "awaiting the operator's confirmation", hazard, what, describe(msg),
                           lambda: self.send(client_id, name, what, key, build, confirmed=True))
        self.node.publish(key, msg)
        self.node.count("commands_sent")
        self.node.event("info", "operator_command", f"{who}: {what}", operator=who, command=what,
                        key=self.node.keys.relative(key), message=m.to_builtins(msg))
        if hazard is not None:
            log_sent(self.node, hazard, msg, who, key)
        return Outcome(True)

    def operator_command(self, client_id: int, name: str, action: str, args: dict[str, object]) -> Outcome:
        label = action + (f" {args['name']}" if "name" in args else "")
        return self.send(client_id, name, label, self.node.keys.session("operator"),
                         lambda t, who: m.OperatorCommand(t=t, source="sim", action=action, args=dict(args),
                                                          operator=who))

    def lamp(self, client_id: int, name: str, cmd: m.LampCommand) -> Outcome:
        what = f"lamp {cmd.mode} az {cmd.azimuth_deg:g} rate {cmd.rate_deg_s:g} {'on' if cmd.on else 'off'}"
        return self.send(client_id, name, what, self.node.keys.lamp_cmd, lambda t, _who: _restamp(cmd, t))

    def fault(self, client_id: int, name: str, target: str, kind: str, value: float, duration_s: float) -> Outcome:
        """A fault from now on for `duration_s` of testbed time (0: until cleared with kind `clear`)."""
        what = f"fault {kind} on {target} ({value:g}" + (f", {duration_s:g} s)" if duration_s > 0 else ")")
        return self.send(client_id, name, what, self.node.keys.fault, lambda t, who: m.FaultInjection(
            t=t, source="sim", target=target, kind=kind, value=value, t_start=t,
            t_end=t + duration_s if duration_s > 0 else None, operator=who))

    def hv(self, client_id: int, name: str, on: bool) -> Outcome:
        """The PPU's high voltage on or off (every channel)."""
        return self.send(client_id, name, f"PPU HV {'on' if on else 'off'}", self.node.keys.ppu_cmd,
                         lambda t, who: m.PpuCommand(t=t, source="sim", hv_on=on, operator=who))

    def source(self, client_id: int, name: str, channel: str, mode: str) -> Outcome:
        if channel not in CHANNELS or mode not in MODES:
            self.node.count("commands_refused")
            self.node.event("warning", "command_refused", f"refused source {channel!r:.40} -> {mode!r:.10} from "
                            f"client {client_id}: no such channel or mode", client=client_id)
            return Outcome(False, f"no channel {channel!r:.40} with mode {mode!r:.10} (modes: auto, hw, sim)")
        selected = mode if mode in ("hw", "sim") else "sim"  # the router ignores `selected` for auto
        return self.send(client_id, name, f"source {channel} -> {mode}", self.node.keys.routing(f"set/{channel}"),
                         lambda t, who: m.SourceSelection(t=t, source="sim", channel=channel, mode=mode,
                                                          selected=selected, reason=f"operator {who}"))


def _restamp(msg: m.Msg, t: float) -> m.Msg:
    """The same command stamped with the testbed time at which it is sent."""
    return msgspec.structs.replace(msg, t=t)
