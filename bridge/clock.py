"""Testbed time behind one interface: the wall clock (real-time HIL) or a published simulated clock (fast mode).

A node only ever asks two things of its clock: `now()` and `wait_until(t)`. In real-time mode `wait_until` sleeps.
In fast mode it is a time-advance request, as in conservative discrete-event co-simulation: the participant says
"I need nothing before t" and blocks; the clock master (the rig's truth simulator) advances testbed time to its next
step only once every participant has asked for a time at or beyond it.

Asking is not enough under load: between the rig and the FSW sit nodes that only forward (the router, the link,
the vision encoder), and the EM's inputs at t are only complete once what the rig published before t has been
handled by the router, what the router published in turn by the link, and so on. So before it lets a participant
run (it wakes one at t, or one has just finished an instant) the master queries every fast-mode node's delivery
ledger (`ClockReport`, `Node.ledger`): for each node, key and publisher, the sequence number of the last message it
has finished handling, against what that publisher has put. It advances only when every node has handled
everything every node published on the keys it subscribes to. One round suffices: a node reads its handled counts
before its published ones and a message counts as handled only after its handler has published what it causes, so
a message still in flight anywhere in a chain shows as unhandled somewhere. Between those instants (the 100 Hz
sensor stream, nobody waiting) the master steps without asking, so the round trips are per control instant, not
per simulation step.

The settle after a participant's run need not stop the master: with `SimClockMaster.overlap` the master steps on
once its own node has what the run sent it, holds what those steps put until the settle is over, and its caller
redoes them if a reaction to the run came meanwhile (the rig, rig/node.py), so nothing differs but the speed.

Two kinds of participant can wake at one instant: a procedure that sends the EM a command at t, and the EM whose
cycle at t reads its commands. So an instant has two phases: phase 0 wakes the commanders (SimClock(phase=0)); once
they have finished t and what they sent has been handled, phase 1 wakes everyone else. Then a run is the same for
the same seed however the machine is loaded.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Callable, Iterable, Protocol

import msgspec
import zenoh

from bridge import messages as m
from bridge.node import CACHE_MAX, Node

log = logging.getLogger(__name__)
EPS = 1e-9
UNCOUNTED = ("/health/", "/session/event", "/clock")  # heartbeats, events and the clock's own traffic: not inputs
CATCH_UP_S = 0.05  # longest a node holds its ledger's answer, waiting to have handled what the query says was put
EXPECT_MAX_BYTES = 1 << 16
_expect_decoder = msgspec.json.Decoder(dict[str, dict[str, int]])


_COUNTED: dict[str, bool] = {}


def _counted(key: str) -> bool:
    """Whether the ledgers balance the messages on `key` (it is none of UNCOUNTED); asked for every key of every
    ledger in every round, so remembered."""
    hit = _COUNTED.get(key)
    if hit is None:
        if len(_COUNTED) >= CACHE_MAX:
            _COUNTED.clear()
        hit = _COUNTED[key] = not any(u in key for u in UNCOUNTED)
    return hit


def counted(published: dict[str, int]) -> dict[str, int]:
    """The entries of a node's per-key `published` counts that the ledgers count."""
    return {key: n for key, n in list(published.items()) if _counted(key)}


class Clock(Protocol):
    def now(self) -> float: ...

    def wait_until(self, t: float) -> bool:
        """Block until testbed time reaches `t`; False if the clock was stopped first."""
        ...

    def stop(self) -> None: ...


class WallClock:
    """Real-time mode: testbed time is Unix time, shared by every machine that keeps NTP."""

    def __init__(self, node: Node | None = None) -> None:
        self._stopped = threading.Event()
        if node is not None:
            node.attach_clock(self)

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
    """Fast mode, any node but the master: follows the published clock and answers the master's ledger query.

    `participant`: the master waits for its time-advance requests. `phase` 0 for a commander (see the module
    docstring). `source`: read the time of another clock in this process instead of the bus (the embedded link
    stamps the EM's telemetry at the instant the EM sent it, not whenever the clock message reaches its thread).
    `ledger` False: an onlooker off the simulation's path (the dashboard), which the master never waits for."""

    def __init__(self, node: Node, participant: bool = True, phase: int = 1, source: "SimClock | None" = None,
                 ledger: bool = True) -> None:
        self._node = node
        self._participant = participant
        self._phase = phase
        self._source = source
        self._t = float("-inf")
        self._t_phase = 1
        self._t_next: float | None = None
        self._cond = threading.Condition()
        self._stopped = False
        self._ledger = ledger
        self._queryable: zenoh.Queryable | None = None
        self._queries: queue.Queue[zenoh.Query | None] = queue.Queue()
        self._answered: tuple[int, bytes] | None = None  # (ledger generation, the answer made at it)
        self._start_lock = threading.Lock()
        node.attach_clock(self)
        if source is None:
            node.subscribe(node.keys.clock, self._on_clock, m.Clock)

    def start(self) -> None:
        """Answer the master's ledger query from now on (Node.start, once the node's subscriptions are declared: a
        node the master counts must already hear what it is counted for). A participant starts at its first wait."""
        with self._start_lock:
            if self._ledger and self._queryable is None and not self._stopped:
                self._queryable = self._node.session.declare_queryable(
                    self._node.keys.clock_report(self._node.name), self._queries.put)
                threading.Thread(target=self._answer, name=f"{self._node.name}-ledger", daemon=True).start()

    def _on_clock(self, msg: m.Clock, _key: str) -> None:
        with self._cond:
            if (msg.t, msg.phase) > (self._t, self._t_phase):
                self._t, self._t_phase = msg.t, msg.phase
                self._cond.notify_all()

    def _answer(self) -> None:
        """The ledger's own thread: a query may wait (up to CATCH_UP_S) for this node to catch up."""
        while (query := self._queries.get()) is not None:
            try:
                self._on_query(query)
            except zenoh.ZError:  # the master left meanwhile
                pass
            finally:
                query.drop()  # the end of the replies: the master's get returns without waiting for its time-out

    def _on_query(self, query: zenoh.Query) -> None:
        """Answer with this node's ledger, once it has handled what the query says was put on its keys (at most
        CATCH_UP_S later): then the master's next round finds it caught up, instead of polling it."""
        try:
            payload = query.payload
            data = payload.to_bytes() if payload is not None else b""
            if len(data) > EXPECT_MAX_BYTES:
                raise msgspec.DecodeError(f"{len(data)} bytes")
            expect = _expect_decoder.decode(data) if data else {}
        except msgspec.DecodeError:
            self._node.count("clock_queries_refused")
            expect = {}
        if expect:
            self._node.wait_handled(expect, CATCH_UP_S)
        generation = self._node.ledger_generation()  # read before the ledger: a change meanwhile makes a new one
        if self._answered is None or self._answered[0] != generation:
            handled, published, subs = self._node.ledger()
            report = m.ClockReport(t=self.now(), source="sim", node=self._node.name, instance=self._node.instance,
                                   published=published, handled=handled, subscriptions=subs,
                                   participant=self._participant, phase=self._phase, t_next=self._t_next)
            self._answered = generation, m.encode(report)
        # own key: one reply each; the same answer while nothing changed (a node off the chain in a second round)
        query.reply(self._node.keys.clock_report(self._node.name), self._answered[1])

    def now(self) -> float:
        if self._source is not None:
            return self._source.now()
        return max(self._t, 0.0)

    def _request(self, t: float) -> None:
        self._t_next = t
        self._node.publish(self._node.keys.clock_request,
                           m.ClockRequest(t=self.now(), source="sim", node=self._node.name, t_next=t,
                                          phase=self._phase, published=counted(self._node.published)))

    def _reached(self, t: float) -> bool:
        return self._t > t + EPS or (self._t >= t - EPS and self._t_phase >= self._phase)

    def wait_until(self, t: float) -> bool:
        if self._participant:
            self._node.start()
            self._request(t)
        with self._cond:
            while not self._reached(t) and not self._stopped:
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
        with self._start_lock:
            queryable, self._queryable = self._queryable, None
        if queryable is not None:
            queryable.undeclare()
            self._queries.put(None)


class SimClockMaster:
    """Fast mode, the one node that owns testbed time (the rig).

    `participants`: nodes whose time-advance requests it waits for; `members`: nodes that only forward, whose
    ledgers must be up before the first step. `join()` waits for all of them. `wait_until(t)` advances the clock to
    `t` once no participant still needs an earlier time and, whenever a participant is about to run, every node's
    ledger balances. A participant whose liveliness token vanishes stops being waited for (with an event)."""

    WRITE_OFF_S = 2.0  # a node that has never had a single message of a publisher on a key: sent before it listened
    LOST_S = 30.0  # a message owed this long was lost (a dropped link record): written off so the run goes on
    QUERY_TIMEOUT_S = 2.0
    DEFER_WAIT_S = 0.05  # longest the master waits for a run's messages to itself before it settles instead

    def __init__(self, node: Node, participants: Iterable[str], t0: float = 0.0, stall_warn_s: float = 5.0,
                 members: Iterable[str] = ()) -> None:
        self._node = node
        self._t = t0
        self._phase = -1
        self._step = 0
        self._expected = set(participants)
        self._declared = frozenset(self._expected)  # named at start: then no one else takes part (bridge/trust.py)
        self._ghosts: set[str] = set()
        self._members = set(members) | self._expected
        self._requests: dict[str, float] = {}
        self._commanders: set[str] = set()
        self._written_off: dict[tuple[str, str, str], int] = {}
        self._owed_since: dict[tuple[str, str, str], float] = {}
        self._match: dict[tuple[str, ...], Callable[[str], bool]] = {}  # see _matcher
        self._put_seen: dict[str, dict[str, int]] = {}  # key -> publisher -> what it had put, by the last round
        self._subs_seen: dict[str, set[str]] = {}  # node -> its subscriptions in the last round
        self._subs_new: dict[str, tuple[list[str], list[str]]] = {}  # node -> (before, new) at the last round
        self._cond = threading.Condition()
        self._stopped = False
        self._stall_warn_s = stall_warn_s
        self._ran: set[str] = set()  # the participants woken since the last settle
        self._asked: dict[str, dict[str, int] | None] = {}  # participant -> `published` of its latest request
        self._sent_settled: dict[str, int] = {}  # node -> what the ledgers count of its puts, at the last round
        self.rounds = 0
        self.settled_t = -math.inf  # the latest instant before which everything published has been handled
        self._on_wake: Callable[[], None] | None = None  # see overlap()
        self._pool: ThreadPoolExecutor | None = None
        self._deferred: tuple[float, Future[None]] | None = None  # (instant, its settle running beside the steps)
        self.fence: frozenset[str] | None = None  # while one runs: the keys the runners sent this node (see overlap)
        node.attach_clock(self)
        if self._declared:
            node.expect_senders(node.keys.clock_request, tuple(sorted(self._declared)))
        node.subscribe(node.keys.clock_request, self._on_request, m.ClockRequest)
        self._live = node.watch_peers(self._on_liveliness)  # another instance's tokens: refused there
        self._publish()

    def _publish(self) -> None:
        self._node.publish(self._node.keys.clock, m.Clock(t=self._t, source="sim", step=self._step,
                                                          phase=self._phase))

    def _on_request(self, msg: m.ClockRequest, _key: str) -> None:
        with self._cond:
            self._expected.add(msg.node)
            if msg.phase == 0:
                self._commanders.add(msg.node)
            self._requests[msg.node] = max(msg.t_next, self._requests.get(msg.node, -math.inf))
            self._asked[msg.node] = msg.published
            behind = msg.t_next <= self._t + EPS
            self._cond.notify_all()
        if behind:  # a late joiner may have missed the clock message that already satisfies it
            self._publish()

    def _on_liveliness(self, name: str, alive: bool) -> None:
        if alive:
            return
        with self._cond:
            if name not in self._expected and name not in self._members:
                return
            self._expected.discard(name)
            self._members.discard(name)
            self._requests.pop(name, None)
            self._cond.notify_all()
        self._node.event("warning", "clock_participant_lost",
                         f"fast-mode clock no longer waits for {name}: its node left the bus", node_name=name)

    # --- ledgers ----------------------------------------------------------------------------------------------

    def _reports(self, only: tuple[str, ...] = ()) -> dict[str, m.ClockReport]:
        """Every fast-mode node's ledger (or those of `only`), this one's included; reports of another testbed
        instance are refused. The query carries what every node had put by the last round (and this one now): each
        node answers once it has handled that much of it, so a round is seldom wasted on a node still working."""
        out: dict[str, m.ClockReport] = {}
        node = self._node
        expect = dict(self._put_seen)
        for key, n in node.ledger()[1].items():
            if _counted(key):
                expect[key] = {**expect.get(key, {}), node.name: n}
        payload = msgspec.json.encode(expect)
        asked = [node.session.get(node.keys.clock_report(name), timeout=self.QUERY_TIMEOUT_S,
                                  consolidation=zenoh.ConsolidationMode.NONE, payload=payload)
                 for name in only or ("*",)]  # all asked before any answer is read
        for reply in (r for replies in asked for r in replies):
            try:
                report = m.decode(reply.ok.payload.to_bytes(), m.ClockReport)
            except (*m.DecodeError, AttributeError, TypeError):  # an error reply or a foreign payload
                node.count("clock_reports_refused")
                continue
            if node.instance and report.instance and report.instance != node.instance:
                node.count("foreign_refused")
                continue
            out[report.node] = report
            self._members.add(report.node)  # from now on its ledger is required (until its token vanishes)
            if report.participant and self._declared and report.node not in self._declared:
                self._refuse_ghost(report.node)  # its ledger counts, its time requests do not
            elif report.participant:
                with self._cond:
                    self._expected.add(report.node)
                    if report.phase == 0:
                        self._commanders.add(report.node)
                    if report.t_next is not None:
                        self._requests[report.node] = max(report.t_next, self._requests.get(report.node, -math.inf))
        handled, published, subs = node.ledger()
        out[node.name] = m.ClockReport(t=self._t, node=node.name, published=published, handled=handled,
                                       subscriptions=subs)
        self.rounds += 1
        for report in out.values():  # subscriptions declared since the previous round (see _owed)
            prev = self._subs_seen.get(report.node)
            self._subs_new[report.node] = (sorted(prev or ()), [s for s in report.subscriptions
                                                               if prev is not None and s not in prev])
            self._subs_seen[report.node] = set(report.subscriptions)
        # what the nodes not asked this round had put stays as they last said
        seen = {k: {p: n for p, n in by.items() if p not in out} for k, by in self._put_seen.items()} if only else {}
        for report in out.values():
            total = 0
            for key, n in report.published.items():
                if _counted(key):
                    seen.setdefault(key, {})[report.node] = n
                    total += n
            self._sent_settled[report.node] = total
        self._put_seen = seen
        return out

    def _refuse_ghost(self, name: str) -> None:
        self._node.count("sender_refused")
        if name not in self._ghosts:
            self._ghosts.add(name)
            self._node.event("warning", "sender_refused", f"fast clock: {name} claims to take part but was not "
                             f"named at start ({', '.join(sorted(self._declared))}); its time requests are ignored",
                             publisher=name)

    def _matcher(self, subs: list[str]) -> Callable[[str], bool]:
        """Whether a key is in one of `subs` (a node's subscriptions), remembered per set of subscriptions and key:
        a round asks it of every key of every ledger for every node."""
        ident = tuple(subs)
        match = self._match.get(ident)
        if match is None:
            if len(self._match) >= CACHE_MAX:
                self._match.clear()
            exprs = [zenoh.KeyExpr(s) for s in subs]
            hits: dict[str, bool] = {}

            def match(key: str) -> bool:
                hit = hits.get(key)
                if hit is None:
                    if len(hits) >= CACHE_MAX:
                        hits.clear()
                    ke = zenoh.KeyExpr(key)
                    hit = hits[key] = any(e.intersects(ke) for e in exprs)
                return hit

            self._match[ident] = match
        return match

    def _owed(self, reports: dict[str, m.ClockReport]) -> list[tuple[str, str, str]]:
        """(subscriber, publisher, key) of every message some node has not yet finished handling."""
        owed = []
        now = time.monotonic()
        subscribers = [(sub, self._matcher(sub.subscriptions)) for sub in reports.values()]
        for pub in reports.values():
            for key, n in pub.published.items():
                if not _counted(key):
                    continue
                for sub, subscribes in subscribers:
                    if not subscribes(key):
                        continue
                    ck = (sub.node, pub.node, key)
                    got = sub.handled.get(key, {}).get(pub.node, 0)
                    before, new = self._subs_new.get(sub.node, ((), []))
                    if got == 0 and new and self._matcher(new)(key) and not self._matcher(before)(key):
                        # A subscription declared since the last round (a procedure's, as it starts): what was put
                        # before it never comes. Nothing else runs while a participant does, so that is all of n.
                        self._written_off[ck] = max(n, self._written_off.get(ck, 0))
                    if max(got, self._written_off.get(ck, 0)) >= n:
                        self._owed_since.pop(ck, None)
                        continue
                    if now - self._owed_since.setdefault(ck, now) > (self.WRITE_OFF_S if got == 0 else self.LOST_S):
                        # Never one message of this publisher on this key: they were put before the node listened.
                        # (Or, after LOST_S, one was lost on the way.)
                        self._written_off[ck] = n
                        self._node.count("clock_undelivered_written_off", n)
                        continue
                    owed.append(ck)
        return owed

    def settle(self, only: tuple[str, ...] = ()) -> None:
        """Put this node's open batch and block until every node (or every node of `only`, if each is a member)
        has handled everything put so far (the rig before it offers a camera frame: the encoder and the router)."""
        self._node.flush()
        with self._cond:
            targeted = bool(only) and set(only) <= self._members
        self._settle(only if targeted else ())

    def _settle(self, only: tuple[str, ...] = ()) -> None:
        """Block until every node (or those of `only`) has handled everything put so far (or the clock is stopped).
        A member whose ledger did not come back this round (busy in a long handler) counts as owing."""
        since = waited = time.monotonic()
        pause = 0.0  # between rounds: none at first (the nodes hold their answers until caught up), then up to 8 ms
        while not self._stopped and (owed := self._owed_or_silent(self._reports(only), only)):
            if time.monotonic() - waited > self._stall_warn_s:
                self._held(since, "not yet handled " + ", ".join(f"{k} from {p} by {s}" for s, p, k in owed[:5]),
                           sorted({s for s, _p, _k in owed}))
                waited = time.monotonic()
            time.sleep(pause)
            pause = min(2 * pause or 0.0005, 0.008)

    def _owed_or_silent(self, reports: dict[str, m.ClockReport], only: tuple[str, ...] = ()
                        ) -> list[tuple[str, str, str]]:
        with self._cond:
            asked = self._members & set(only) if only else self._members
            silent = [(n, "", "(no ledger)") for n in sorted(asked - set(reports))]
        return silent or self._owed(reports)

    def join(self, timeout_s: float = 60.0) -> bool:
        """Wait until every expected participant and member answers the ledger query (before the first step)."""
        end = time.monotonic() + timeout_s
        missing: set[str] = set()
        while not self._stopped and time.monotonic() < end:
            reports = self._reports()
            with self._cond:
                missing = (self._members - set(reports)) | {n for n in self._expected if n not in self._requests}
            if not missing:
                return True
            time.sleep(0.1)
        log.warning("fast clock starts without %s", ", ".join(sorted(missing)))
        return False

    # --- stepping ---------------------------------------------------------------------------------------------
    # Testbed time is (t, phase); the master starts at (t0, -1): time exists, nobody runs yet. A participant asks
    # for (t_next, its phase) and runs once the clock reaches it ("woken"); it blocks the master from passing its
    # instant until it asks again. (A drifting EM clock asks for off-grid times: it wakes at the first step at or
    # after its request.)

    def _woken(self, n: str) -> bool:
        r = self._requests.get(n, -math.inf)
        return r < self._t - EPS or (r <= self._t + EPS and self._phase >= (0 if n in self._commanders else 1))

    def _blocking(self, t: float) -> list[str]:
        return sorted(n for n in self._expected if self._woken(n) and self._requests.get(n, -math.inf) < t - EPS)

    def _waking(self, t: float, phase: int) -> set[str]:
        """Participants not yet woken that (t, phase) wakes."""
        return {n for n in self._expected if not self._woken(n) and (
            (r := self._requests.get(n, math.inf)) < t - EPS
            or (r <= t + EPS and phase >= (0 if n in self._commanders else 1)))}

    def _put_since_settled(self, ran: set[str]) -> bool:
        """Whether a participant woken at the last instant put anything the ledgers count while it ran (then it must
        be handled before the clock passes; a run that put nothing, a procedure's quiet tick, leaves the testbed
        settled). Called with the condition held, once the woken have asked again."""
        return any((asked := self._asked.get(n)) is None or sum(asked.values()) != self._sent_settled.get(n)
                   for n in ran)

    def _held(self, since: float, what: str, nodes: list[str]) -> None:
        """Say, every `stall_warn_s` while it lasts, that testbed time is not moving: a `clock_held` event (recorded;
        `hil run` and `hil demo` print it), put at once, since nothing else goes out while the clock is held."""
        self._node.event("warning", "clock_held", f"fast clock held at t = {self._t:.3f} s for "
                         f"{time.monotonic() - since:.0f} s, {what}", t_held=self._t, nodes=nodes)
        self._node.flush()

    def now(self) -> float:
        return self._t

    def wait_until(self, t: float) -> bool:
        since = waited = time.monotonic()
        with self._cond:
            # Someone ran since the last settle (woken by the last step): what it put must be handled before the
            # clock passes, even if its next request came in before this step looked (then nobody blocks it); a
            # run that put nothing the ledgers count (a procedure's quiet tick) leaves the testbed settled.
            ran, self._ran = self._ran, set()
            while not self._stopped and self._blocking(t):
                self._cond.wait(0.5)
                if time.monotonic() - waited > self._stall_warn_s:
                    self._held(since, "waiting for " + ", ".join(self._blocking(t)), self._blocking(t))
                    waited = time.monotonic()
            busy = self._put_since_settled(ran)
            first = self._waking(t, 0)
            both = self._waking(t, 1)
        two_phases = bool(first) and bool(both - first)
        stepped = True  # the rig has stepped since the last settle (not so between an instant's two phases)
        for phase in ((0, 1) if two_phases else (1,)):
            if self._stopped:
                return False
            waking = first if phase == 0 else both
            if busy and not waking and self._pool is not None:  # see overlap()
                if not self._defer(ran, t):  # what the run sent this node is late: settle it now, the same way
                    self._settle()
                    self.settled_t = max(self.settled_t, t)
                busy = False  # the steps' batch goes out with the next one
            elif busy or (waking and stepped):
                self.settle()  # the steps since the last instant, and what was sent before, handled before anyone runs
                self.settled_t = max(self.settled_t, t)
            with self._cond:
                if (t, phase) > (self._t, self._phase):
                    self._t, self._phase = t, phase
                    self._step += 1
            self._publish()
            if busy or waking:
                if waking and self._on_wake is not None:
                    self._on_wake()
                self._node.flush()  # the clock message that wakes them, at once
            self._ran |= waking
            if phase == 0:  # the commanders finish t (and ask for more) before the others run at t
                with self._cond:
                    while not self._stopped and any(self._requests.get(n, -math.inf) <= t + EPS
                                                    for n in first if n in self._expected):
                        self._cond.wait(0.5)
                    busy = self._put_since_settled(first)
                stepped = False
        return not self._stopped

    # --- a settle beside the steps ----------------------------------------------------------------------------

    def overlap(self, on_wake: Callable[[], None]) -> None:
        """Let the settle after a participant's run go on beside the steps that follow it (the rig's loop).

        When no one wakes at the next step, the master waits only until its own node has handled what the runners
        sent it (their requests carry their per-key counts), then settles in the background while the stepping
        thread goes on. That thread's batch (the steps' messages and clock) is held back until the settle is over
        (Node.guard_flush; the caller ends it with `end_overlap` before anything goes out), so no other node sees
        time pass before it has handled the run, as if the master had waited. Meanwhile `fence` names the keys the
        runners sent: of what arrives after a wake the caller takes only those; if anything else arrived by the
        settle's end (another node's reaction to the run: an abort's HV off), the caller goes back to the step
        after the run (`rewind`, Node.rewind_batch) and computes on from there with it, so it acts at the step it
        would have had the master waited. `on_wake()` is called just before a wake goes out: where "after a wake"
        begins."""
        self._on_wake = on_wake
        self._pool = ThreadPoolExecutor(1, thread_name_prefix=f"{self._node.name}-settle")

    def _defer(self, ran: set[str], t: float) -> bool:
        """Start the settle after `ran`'s run in the background (see overlap); False if what the runners sent this
        node did not come within DEFER_WAIT_S (the caller settles at once instead, its batch held all the same)."""
        assert self._pool is not None
        with self._cond:
            asked = [(n, self._asked.get(n)) for n in ran]
        expect: dict[str, dict[str, int]] = {}
        for name, puts in asked:
            if puts is None:
                return False
            for key, n in puts.items():
                expect.setdefault(key, {})[name] = n
        if not self._node.wait_handled(expect, self.DEFER_WAIT_S, unheard=True):
            return False
        self.fence = frozenset(expect)
        self._deferred = t, self._pool.submit(self._settle)
        self._node.guard_flush(self.end_overlap)
        return True

    def end_overlap(self) -> None:
        """Wait for the settle running beside the steps (see overlap) to end; the stepping thread calls it before
        anything it put goes out (at the latest its batch's guard does)."""
        if self._deferred is None:
            return
        (t, settling), self._deferred = self._deferred, None
        self._node.guard_flush(None)
        settling.result()
        self.settled_t = max(self.settled_t, t)
        self.fence = None

    def overlap_over(self) -> bool:
        """Whether the settle running beside the steps has ended (`end_overlap` then returns at once)."""
        return self._deferred is None or self._deferred[1].done()

    def wakes_at(self, t: float) -> bool:
        """Whether `wait_until(t)` would wake a participant (and so put the stepping thread's batch)."""
        with self._cond:
            return bool(self._waking(t, 1) or self._blocking(t))

    def position(self) -> tuple[float, int, int]:
        """Where the clock stands, for `rewind` (the rig going back over steps it computed ahead, unsent)."""
        return self._t, self._phase, self._step

    def rewind(self, position: tuple[float, int, int]) -> None:
        """Go back to a `position` whose later clock messages were never put (they were in a rewound batch)."""
        with self._cond:
            self._t, self._phase, self._step = position

    def stop(self) -> None:
        with self._cond:
            self._stopped = True
            self._cond.notify_all()
        self._node.unsubscribe(self._live)
        if self._pool is not None:
            self._pool.shutdown(wait=False)


def clock_factory(fast: bool, participant: bool = True, phase: int = 1,
                  ledger: bool = True) -> Callable[[Node], Clock]:
    """What a node is constructed with (`Node(..., clock=clock_factory(fast))`): the WallClock in real time, a
    SimClock in fast mode; `Node.start()` then opens its ledger."""
    return lambda node: SimClock(node, participant, phase, ledger=ledger) if fast else WallClock(node)


def make_clock(node: Node, fast: bool, participant: bool = True, phase: int = 1, ledger: bool = True) -> Clock:
    """A clock attached to an already wired node (tests and tools that build a node first), started at once."""
    clock = clock_factory(fast, participant, phase, ledger)(node)
    if isinstance(clock, SimClock):
        clock.start()
    return clock
