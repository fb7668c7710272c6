"""The link as a node on the bridge: EM telemetry (and the PPU's, on hw/actuator/ppu) out as bridge messages,
ground commands, injections and the PPU's HV command in.

`LinkNode(node, transport).run(stop)` works over any already-open transport, so the embedded testbed can run
the virtual EM and the link in one process on a python-can virtual bus; `hil link` opens the transport itself.

The link is where thrust leaves the testbed for the EM, so it is one of the thrust interlock's gates
(bridge/interlock.py): a thrust-making command (THRUSTLEVEL above 0, CONTROL on, HV on) goes to the EM only while a
permit stamped within `fresh_s` of the link's clock has been heard; otherwise it is refused, counted
(`link_commands_interlocked`) and reported with the reason. Everything else (CONTROL off, THRUSTLEVEL 0, attitude
commands, HV off, injections) always passes: making the EM safe never waits for a permit.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable

import can

from bridge import messages as m
from bridge.interlock import InterlockConfig, PermitGate, thrust_refusal
from bridge.node import Node
from bridge.throttle import EventThrottle
from fsw_link.bridge_map import BridgeMap, MapError
from fsw_link.can_log import CanLog, CanLogError, session_log_path
from fsw_link.dictionary import DictionaryError
from fsw_link.link import Link
from fsw_link.stats import LinkStats

log = logging.getLogger(__name__)
REPORT_S = 1.0  # counters to the heartbeat, and one summary event of new link errors, at most this often
RETRY_S = 1.0  # wait after a transport failure before reading again (or reopening)
ERROR_COUNTERS = ("bytes_discarded", "crc_failures", "unknown_ids", "malformed_lengths", "error_frames",
                  "bad_log_lines", "out_of_sequence", "out_of_range", "records_skipped")


class LinkNode:
    """One EM link on one rig's key space.

    `source` tags the published telemetry (`hw` for the real EM, `sim` for the virtual one). `reopen`, if
    given, opens a fresh transport after a failure (a USB adapter unplugged and back), counting into the
    link's stats, e.g. `lambda stats: open_transport(spec, stats)`. `ledger_peer`, in fast mode, names the EM node
    whose records this link handles: each received record counts in the node's delivery ledger once its messages
    are published, so the fast clock waits for the telemetry as it does for bus messages (bridge/clock.py).

    The raw link goes to CAN logs (`can_log.py`): to `can_log` for the node's life if given, and, with
    `session_logs`, to `<session>.can.log` beside each session the session manager records (from its
    `session_started` event to `session_stopped`).
    """

    def __init__(self, node: Node, transport: can.BusABC, bridge_map: BridgeMap | None = None, source: str = "hw",
                 reopen: Callable[[LinkStats], can.BusABC] | None = None, can_log: CanLog | None = None,
                 session_logs: bool = True, ledger_peer: str | None = None,
                 fresh_s: float = InterlockConfig.fresh_s):
        self.node = node
        self.map = bridge_map if bridge_map is not None else BridgeMap.load()
        self.link = Link(transport, self.map.dictionary, clock=lambda: node.now())
        self.link.tap = self._log_frame
        self._cycle = self.map.cycle(source)
        self._reopen = reopen
        self._send_lock = threading.Lock()
        self._reported = dict.fromkeys(ERROR_COUNTERS, 0)
        self._ledger_peer = ledger_peer
        if ledger_peer:
            node.handled_extra(node.keys.em_link_records, ledger_peer, 0)
        self._events = EventThrottle(node, REPORT_S)  # a 100 Hz injection failing must not flood the log
        self.can_log = can_log
        self.session_log: CanLog | None = None
        self.gate = PermitGate(fresh_s).listen(node)
        node.subscribe(node.keys.em_cmd, self._on_command, m.GroundCommand)
        node.subscribe(node.keys.em_injections, self._on_injection, m.SensorInjection)
        node.subscribe(node.keys.ppu_cmd, self._on_hv, m.PpuCommand)
        self._tlm_keys = {tm.name: node.keys.at(tm.key) for tm in self.map.telemetry}
        if session_logs:
            node.subscribe(node.keys.session("event"), self._on_session_event, m.SessionEvent)

    # --- CAN logs -------------------------------------------------------------------------------------------------

    def _log_frame(self, frame: can.Message, received: bool) -> None:
        for log in (self.can_log, self.session_log):
            if log is not None:
                log.write(frame, received)

    def _on_session_event(self, msg: m.SessionEvent, _key: str) -> None:
        if msg.kind == "session_started" and isinstance(msg.data.get("path"), str):
            self._close_session_log()
            try:
                self.session_log = CanLog(session_log_path(msg.data["path"]))
            except CanLogError as exc:
                self._events.event("error", "link_can_log_failed", f"session CAN log not written: {exc}")
                return
            self.node.event("info", "link_can_log", f"raw link to {self.session_log.path}",
                            path=str(self.session_log.path))
        elif msg.kind == "session_stopped":
            self._close_session_log()

    def _close_session_log(self) -> None:
        log, self.session_log = self.session_log, None
        if log is not None:
            log.close()

    # --- testbed -> EM ---------------------------------------------------------------------------------------------

    def _on_command(self, msg: m.GroundCommand, _key: str) -> None:
        self._forward(msg, lambda: self.map.ground_command(msg), f"ground command {msg.command}")

    def _forward(self, msg: m.Msg, build: Callable[[], tuple[str, dict[str, float]]], what: str) -> None:
        """Send a command to the EM, unless it makes thrust and the interlock's gate is closed."""
        thrust = thrust_refusal(msg)
        why = self.gate.closed_because(self.node.now()) if thrust else ""
        if why:
            self.node.count("link_commands_interlocked")
            self._events.event("critical", "interlock", f"{what} not sent ({thrust}): {why}", refused=thrust,
                               reason=why)
            return
        self._send(build, what)

    def _on_injection(self, msg: m.SensorInjection, _key: str) -> None:
        self._send(lambda: self.map.injection(msg), f"{msg.channel} injection")

    def _on_hv(self, msg: m.PpuCommand, _key: str) -> None:
        self._forward(msg, lambda: self.map.hv_command(msg), f"PPU HV {'on' if msg.hv_on else 'off'}")

    def _send(self, build: Callable[[], tuple[str, dict[str, float]]], what: str) -> None:
        try:
            name, values = build()
            with self._send_lock:
                self.link.send(name, values)
        except (MapError, DictionaryError) as exc:
            self.node.count("link_commands_rejected")
            self._events.event("warning", "link_command_rejected", f"{what} not sent: {exc}")
        except can.CanError as exc:
            self._events.event("error", "link_send_failed", f"{what} not sent: {exc}")

    # --- EM -> testbed ---------------------------------------------------------------------------------------------

    def run(self, stop: threading.Event) -> None:
        """Publish telemetry until `stop` is set."""
        next_report = time.monotonic() + REPORT_S
        while not stop.is_set():
            try:
                record = self.link.recv(timeout=0.1)
            except can.CanError as exc:
                self._transport_failed(exc, stop)
                continue
            if record is not None:
                try:
                    done = self._cycle.push(record)
                except m.DecodeError as exc:  # a value beyond what the message type declares: refused, counted
                    self.node.count("link_telemetry_refused")
                    self._events.event("error", "link_telemetry_refused", f"EM telemetry {record.name} refused: {exc}")
                    continue
                for name, msg in done:
                    self.node.publish(self._tlm_keys[name], msg)
                if self._ledger_peer:
                    self.node.handled_extra(self.node.keys.em_link_records, self._ledger_peer)
            if time.monotonic() >= next_report:
                self.report()
                next_report = time.monotonic() + REPORT_S
        self.report()

    def _transport_failed(self, exc: can.CanError, stop: threading.Event) -> None:
        self.node.count("link_transport_errors")
        self._events.event("error", "link_transport_failed", f"link transport failed: {exc}")
        if stop.wait(RETRY_S) or self._reopen is None:
            return
        try:
            transport = self._reopen(self.link.stats)
        except (ValueError, can.CanError, OSError) as reopen_exc:
            log.warning("link: reopening the transport failed: %s", reopen_exc)
            return
        with self._send_lock:
            self.link.replace_transport(transport)
        self.node.event("info", "link_transport_reopened", f"link transport reopened: {transport.channel_info}")

    def report(self) -> None:
        """Link counters into the node's heartbeat, and one event summing up the errors since the last report."""
        for log in (self.can_log, self.session_log):
            if log is not None:
                log.flush()
        health = self.link.health()
        for name, value in health.items():
            if not math.isnan(value):  # no clock estimate before the first status record
                self.node.counters[f"link_{name}"] = value
        new = {k: health[k] - self._reported[k] for k in ERROR_COUNTERS if health[k] > self._reported[k]}
        if new:
            self._reported.update({k: health[k] for k in new})
            text = ", ".join(f"+{v:g} {k}" for k, v in new.items())
            self.node.event("warning", "link_errors", f"link: {text}", **new)

    def close(self) -> None:
        self.link.close()
        self._close_session_log()
        if self.can_log is not None:
            self.can_log.close()
