"""Testbed time behind one interface: the wall clock (real-time HIL) or a published simulated clock (fast mode).

A node only ever asks two things of its clock: `now()` and `wait_until(t)`. In real-time mode `wait_until` sleeps.
In fast mode it is a time-advance request, as in conservative discrete-event co-simulation: the participant says
"I need nothing before t" and blocks; the clock master (the rig's truth simulator) advances testbed time to its next
step only once every participant has asked for a time at or beyond it. So the participants' work at each instant
is done before the simulation moves past it, runs go as fast as the slowest node allows, and a run is the same for
the same seed however the machine is loaded.

Ordering relies on Zenoh delivering one session's messages in order: a participant publishes its outputs for
time t (say, a thruster command) before its request for the next time, so the master has them before it steps.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Iterable, Protocol

import zenoh

from bridge import messages as m
from bridge.node import Node

log = logging.getLogger(__name__)
EPS = 1e-9


class Clock(Protocol):
    def now(self) -> float: ...

    def wait_until(self, t: float) -> bool:
        """Block until testbed time reaches `t`; False if the clock was stopped first."""
        ...

    def stop(self) -> None: ...


class WallClock:
    """Real-time mode: testbed time is Unix time, shared by every machine that keeps NTP."""

    def __init__(self) -> None:
        self._stopped = threading.Event()

    def now(self) -> float:
        return time.time()

    def wait_until(self, t: float) -> bool:
        while not self._stopped.is_set():
            dt = t - time.time()
            if dt <= 0:
                return True
            self._stopped.wait(min(dt, 0.5))
        return False

    def stop(self) -> None:
        self._stopped.set()


class SimClock:
    """Fast mode, any node but the master: follows the published clock; if `participant`, the master waits for it."""

    def __init__(self, node: Node, participant: bool = True) -> None:
        self._node = node
        self._participant = participant
        self._t = float("-inf")
        self._cond = threading.Condition()
        self._stopped = False
        node.subscribe(node.keys.clock, self._on_clock, m.Clock)

    def _on_clock(self, msg: m.Clock, _key: str) -> None:
        with self._cond:
            if msg.t > self._t:
                self._t = msg.t
                self._cond.notify_all()

    def now(self) -> float:
        return max(self._t, 0.0)

    def _request(self, t: float) -> None:
        self._node.publish(self._node.keys.clock_request,
                           m.ClockRequest(t=self.now(), source="sim", node=self._node.name, t_next=t,
                                          published=dict(self._node.published)))

    def wait_until(self, t: float) -> bool:
        if self._participant:
            self._request(t)
        with self._cond:
            while self._t < t - EPS and not self._stopped:
                if not self._cond.wait(1.0) and self._participant:
                    # Still held after a second: the request (or the clock's answer) may have been published
                    # before the peers had linked up, and lost. Asking again is harmless: the master keeps the
                    # latest request per node, and answers one it already satisfies by republishing the clock.
                    self._cond.release()
                    try:
                        self._request(t)
                    finally:
                        self._cond.acquire()
            return not self._stopped

    def stop(self) -> None:
        with self._cond:
            self._stopped = True
            self._cond.notify_all()


class SimClockMaster:
    """Fast mode, the one node that owns testbed time (the rig). `wait_until(t)` advances the clock to `t` as soon
    as every participant has requested `t` or later and everything they published before asking, on keys this node
    subscribes to, has been handled; a participant whose liveliness token vanishes stops being waited for (with an
    event), and one that (re)appears with a request joins again."""

    DELIVERY_GRACE_S = 0.2

    def __init__(self, node: Node, participants: Iterable[str], t0: float = 0.0, stall_warn_s: float = 5.0) -> None:
        self._node = node
        self._t = t0
        self._step = 0
        self._expected = set(participants)
        self._requests: dict[str, float] = {}
        self._published: dict[str, dict[str, int]] = {}  # per participant, its latest per-key publish counts
        self._watched: dict[str, bool] = {}  # key -> whether this node subscribes to it
        self._baseline: dict[str, int] = {}  # per key: messages sent that will never arrive (before we listened)
        self._cond = threading.Condition()
        self._stopped = False
        self._stall_warn_s = stall_warn_s
        node.subscribe(node.keys.clock_request, self._on_request, m.ClockRequest)
        self._live = node.session.liveliness().declare_subscriber(node.keys.alive("*"), self._on_liveliness)
        self._publish()

    def _publish(self) -> None:
        self._node.publish(self._node.keys.clock, m.Clock(t=self._t, source="sim", step=self._step))

    def _on_request(self, msg: m.ClockRequest, _key: str) -> None:
        with self._cond:
            self._expected.add(msg.node)
            self._requests[msg.node] = msg.t_next
            self._published[msg.node] = msg.published
            behind = msg.t_next <= self._t + EPS
            self._cond.notify_all()
        if behind:  # a late joiner may have missed the clock message that already satisfies it
            self._publish()

    def _on_liveliness(self, sample: zenoh.Sample) -> None:
        if sample.kind != zenoh.SampleKind.DELETE:
            return
        name = str(sample.key_expr).rsplit("/", 1)[-1]
        with self._cond:
            if name not in self._expected:
                return
            self._expected.discard(name)
            self._requests.pop(name, None)
            self._cond.notify_all()
        self._node.event("warning", "clock_participant_lost",
                         f"fast-mode clock no longer waits for {name}: its node left the bus", node_name=name)

    def _blocking(self, t: float) -> list[str]:
        # A participant blocks while its latest request is at or before now (it is still working on an instant
        # already reached). A request between now and t does not block: the participant wakes at t, the first
        # step at or after it (a drifting EM clock asks for off-grid times; waiting for it to ask t would deadlock).
        # For requests on the master's grid this is the same as "request < t".
        return sorted(n for n in self._expected
                      if (r := self._requests.get(n, float("-inf"))) < t - EPS and r <= self._t + EPS)

    def _undelivered(self) -> dict[str, int]:
        """Per watched key, how many of the participants' messages have not yet been handled here."""
        owed: dict[str, int] = {}
        for counts in self._published.values():
            for key, n in counts.items():
                watched = self._watched.get(key)
                if watched is None:
                    watched = self._watched[key] = key != self._node.keys.clock_request and self._node.subscribes_to(key)
                if watched:
                    owed[key] = owed.get(key, 0) + n
        return {k: n - self._baseline.get(k, 0) - self._node.delivered.get(k, 0) for k, n in owed.items()
                if n - self._baseline.get(k, 0) > self._node.delivered.get(k, 0)}

    def now(self) -> float:
        return self._t

    def wait_until(self, t: float) -> bool:
        waited = time.monotonic()
        with self._cond:
            while not self._stopped and self._blocking(t):
                self._cond.wait(0.5)
                if time.monotonic() - waited > self._stall_warn_s:
                    log.warning("fast clock held at t=%.3f s waiting for %s", self._t, ", ".join(self._blocking(t)))
                    waited = time.monotonic()
            # Every participant has asked for t; what they published before asking must be handled here first.
            # Messages put before this node subscribed never arrive: after a grace they are written off once.
            grace = time.monotonic() + self.DELIVERY_GRACE_S
            while not self._stopped and (owed := self._undelivered()):
                if time.monotonic() > grace:
                    for key, n in owed.items():
                        self._baseline[key] = self._baseline.get(key, 0) + n
                    self._node.count("clock_undelivered_written_off", sum(owed.values()))
                    break
                self._cond.wait(0.001)
            if self._stopped:
                return False
            self._t = t
            self._step += 1
        self._publish()
        return True

    def stop(self) -> None:
        with self._cond:
            self._stopped = True
            self._cond.notify_all()
        self._live.undeclare()


def make_clock(node: Node, fast: bool, participant: bool = True) -> Clock:
    """The clock a follower node uses: WallClock in real time, SimClock in fast mode. Sets `node.now` to it."""
    clock: Clock = SimClock(node, participant) if fast else WallClock()
    node.now = clock.now
    return clock
