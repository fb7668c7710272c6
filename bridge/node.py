"""A node on the bus: typed publish/subscribe, counters, heartbeat and a liveliness token.

Every testbed process is one Node (or a few). It is the only place that touches Zenoh publishers and
subscribers, so every node counts the same things the same way: messages in and out, decode errors, callback
errors, loop overruns, plus whatever counters the node adds (link statistics, frames lost, ...). A payload that
does not decode as the expected type (malformed, too large, too deep, or a value beyond the range its type declares)
is counted in `decode_errors`, logged and reported as a SessionEvent (at most one a second per key, with the count
since the last), and the subscriber carries on with the next message. A message this node would publish with a value
beyond its declared range (a NaN from a model, say) is not published: it is counted in `publish_refused` and
reported the same way, so nothing invalid ever leaves a node. The first heartbeat goes out at once.
"""

from __future__ import annotations

import logging
import math
import os
import socket
import threading
import time
from collections import defaultdict
from typing import Any, Callable, TypeVar

import zenoh

from bridge import messages as m
from bridge.deployment import Deployment
from bridge.keys import Keys

log = logging.getLogger(__name__)

M = TypeVar("M", bound=m.Msg)
Callback = Callable[[Any, str], None]


class Node:
    """One named participant of the testbed on one rig's key space."""

    def __init__(self, name: str, deployment: Deployment | None = None, rig: str = "rig1",
                 heartbeat_s: float = 1.0, session: zenoh.Session | None = None) -> None:
        self.name = name
        self.keys = Keys(rig)
        self.deployment = deployment or Deployment()
        self._own_session = session is None
        self.session = session if session is not None else self.deployment.open()
        self.counters: dict[str, float] = defaultdict(float)
        self.published: dict[str, int] = defaultdict(int)  # per key: what this node has put
        self.delivered: dict[str, int] = defaultdict(int)  # per key: what its subscriptions have handled
        for c in ("msgs_in", "msgs_out", "decode_errors", "publish_refused", "callback_errors", "loop_overruns"):
            self.counters[c] = 0.0
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._subscribers: list[Any] = []
        self._typed_exprs: list[zenoh.KeyExpr] = []
        self._pub_lock = threading.Lock()
        self._err_report: dict[str, tuple[float, int]] = {}
        self._report_lock = threading.Lock()
        self._started = time.monotonic()
        self._closed = threading.Event()
        self.now: Callable[[], float] = time.time
        self._token = self.session.liveliness().declare_token(self.keys.alive(name))
        self._heartbeat_s = heartbeat_s
        self._hb = threading.Thread(target=self._heartbeat_loop, name=f"{name}-heartbeat", daemon=True)
        self._hb.start()

    # --- publish / subscribe ------------------------------------------------------------------------------------

    def publish(self, key: str, msg: m.Msg) -> None:
        """Publish `msg` on `key` (reliable; blocks rather than drops when a link is congested). An invalid message
        (see bridge.messages.encode) is not published but counted and reported: a node never sends what it would
        refuse. A caller that must tell someone (an operator's form) checks with `m.encode` first."""
        try:
            payload = m.encode(msg)
        except m.InvalidMessage as exc:
            self._refused(key, msg, exc)
            return
        pub = self._publishers.get(key)
        if pub is None:
            with self._pub_lock:
                pub = self._publishers.get(key)
                if pub is None:
                    pub = self.session.declare_publisher(
                        key, congestion_control=zenoh.CongestionControl.BLOCK,
                        encoding=zenoh.Encoding.APPLICATION_JSON)
                    self._publishers[key] = pub
        pub.put(payload)
        self.counters["msgs_out"] += 1
        self.published[key] += 1

    def subscribe(self, key: str, callback: Callback, msg_type: type[m.Msg] | None = None) -> Any:
        """Call `callback(msg, key)` for each message on `key` that decodes as `msg_type` (None: any message)."""

        def on_sample(sample: zenoh.Sample) -> None:
            k = str(sample.key_expr)
            try:
                msg = m.decode(sample.payload.to_bytes(), msg_type)
            except m.DecodeError as exc:
                self._decode_error(k, exc)
                return
            self.counters["msgs_in"] += 1
            try:
                callback(msg, k)
            except Exception:  # a bug in one handler must not kill the subscriber
                self.counters["callback_errors"] += 1
                log.exception("%s: handler for %s failed", self.name, k)
            finally:
                self.delivered[k] += 1

        sub = self.session.declare_subscriber(key, on_sample)
        self._subscribers.append(sub)
        self._typed_exprs.append(zenoh.KeyExpr(key))
        return sub

    def subscribes_to(self, key: str) -> bool:
        """Whether one of this node's typed subscriptions matches the concrete `key`."""
        ke = zenoh.KeyExpr(key)
        return any(expr.intersects(ke) for expr in self._typed_exprs)

    def subscribe_raw(self, key: str, callback: Callable[[str, bytes], None]) -> Any:
        """Call `callback(key, payload)` with undecoded payloads (the recorder keeps bytes as they came)."""

        def on_sample(sample: zenoh.Sample) -> None:
            self.counters["msgs_in"] += 1
            try:
                callback(str(sample.key_expr), sample.payload.to_bytes())
            except Exception:
                self.counters["callback_errors"] += 1
                log.exception("%s: raw handler failed", self.name)

        sub = self.session.declare_subscriber(key, on_sample)
        self._subscribers.append(sub)
        return sub

    def unsubscribe(self, sub: Any) -> None:
        """Undeclare one subscriber returned by subscribe/subscribe_raw (a procedure run ends, the node lives on)."""
        if sub in self._subscribers:
            self._subscribers.remove(sub)
            sub.undeclare()

    def _decode_error(self, key: str, exc: Exception) -> None:
        self.counters["decode_errors"] += 1
        pending = self._throttle(f"in {key}")
        if pending is not None:
            log.warning("%s: undecodable payload on %s: %s", self.name, key, exc)
            self.event("warning", "decode_error", f"undecodable payload on {key}: {exc}",
                       key=key, suppressed_since_last=pending)

    def _refused(self, key: str, msg: m.Msg, exc: Exception) -> None:
        self.counters["publish_refused"] += 1
        pending = self._throttle(f"out {key}")
        if pending is None:
            return
        log.warning("%s: not publishing an invalid %s on %s: %s", self.name, type(msg).__name__, key, exc)
        if not isinstance(msg, m.SessionEvent):  # an invalid event is only logged: its report could fail the same way
            self.event("error", "publish_refused", f"not published on {key}: {exc}"[:1000], key=key,
                       suppressed_since_last=pending)

    def _throttle(self, what: str) -> int | None:
        """None if `what` was reported less than a second ago (then counted as suppressed), else the number
        suppressed since the last report."""
        with self._report_lock:
            last, pending = self._err_report.get(what, (-math.inf, 0))
            now = time.monotonic()
            if now - last < 1.0:
                self._err_report[what] = (last, pending + 1)
                return None
            self._err_report[what] = (now, 0)
            return pending

    # --- health ---------------------------------------------------------------------------------------------------

    def count(self, name: str, n: float = 1) -> None:
        """Add to one of this node's counters (reported in every heartbeat)."""
        self.counters[name] += n

    def event(self, severity: m.Severity, kind: str, text: str, **data: Any) -> None:
        """Publish a SessionEvent from this node (recorded, shown on the dashboard)."""
        getattr(log, "warning" if severity == "critical" else severity)("%s: %s", self.name, text)
        self.publish(self.keys.session("event"),
                     m.SessionEvent(t=self.now(), source="sim", severity=severity, node=self.name,
                                    kind=kind, text=text, data=data))

    def health(self) -> m.NodeHealth:
        return m.NodeHealth(t=self.now(), source="sim", node=self.name, pid=os.getpid(),
                            host=socket.gethostname(), uptime_s=time.monotonic() - self._started,
                            counters=dict(self.counters))

    def _heartbeat_loop(self) -> None:
        key = self.keys.health(self.name)
        while True:  # the first beat at once: a (re)started node is seen as soon as it is up
            try:
                self.publish(key, self.health())
            except zenoh.ZError:
                if not self._closed.is_set():
                    log.exception("%s: heartbeat failed", self.name)
            if self._closed.wait(self._heartbeat_s):
                return

    # --- lifetime -------------------------------------------------------------------------------------------------

    def close(self) -> None:
        """Undeclare everything; the liveliness token goes with it, so `hil list` drops the node at once."""
        if self._closed.is_set():
            return
        self._closed.set()
        self._hb.join(timeout=2)
        for sub in list(self._subscribers):
            sub.undeclare()
        with self._pub_lock:  # a callback thread may still be declaring one
            publishers = list(self._publishers.values())
        for pub in publishers:
            pub.undeclare()
        self._token.undeclare()
        if self._own_session:
            self.session.close()

    def __enter__(self) -> "Node":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
