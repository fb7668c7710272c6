"""A node on the bus: typed publish/subscribe, counters, heartbeat and a liveliness token.

Every testbed process is one Node (or a few). It is the only place that touches Zenoh publishers and
subscribers, so every node counts the same things the same way: messages in and out, decode errors, callback
errors, loop overruns, plus whatever counters the node adds (link statistics, frames lost, ...). A payload that
does not decode as the expected type (malformed, too large, too deep, or a value beyond the range its type declares)
is counted in `decode_errors`, logged and reported as a SessionEvent (at most one a second per key, with the count
since the last), and the subscriber carries on with the next message. A message this node would publish with a value
beyond its declared range (a NaN from a model, say) is not published: it is counted in `publish_refused` and
reported the same way, so nothing invalid ever leaves a node. The first heartbeat goes out at once.

Guards where messages enter, applied to every typed subscription alike (each refusal counted, and reported as a
SessionEvent at most once a second per kind and key):
- another testbed: every put carries an attachment `instance|publisher|seq`; a message of another testbed instance
  (a second testbed on the same bus, or a node left over from a dead one) is refused (`foreign_refused`);
- another sender: on the keys that steer a run (the clock, verdicts, operator commands: bridge/trust.py) a node of a
  testbed instance takes a message only from the node names trusted there (`sender_refused`);
- another clock: a message whose `t` is more than `max_skew_s` from this node's clock is refused (`stale_refused`,
  `future_refused`), so no filter, unwrapper or staleness test ever sees it. The limit is the deployment's
  (`--max-skew-s`, default 1 s) for the nodes of a testbed instance; a standalone tool or test node, which has no
  instance, checks no skew unless given one.
The attachment's publisher and sequence number also let fast mode's clock master know what each node has handled
(bridge/clock.py).

Time: a node has one clock, given at construction (`clock=`, e.g. bridge.clock.clock_factory), and every message
the node stamps takes its `t` from it. Life: constructed with its clock, subscriptions declared, `start()` (a
fast-mode ledger answers from then on), run until a stop event, `close()`.

Fast mode batches: `batch()` / `flush()` put many messages as one (on `batch/<node>`); every Node unpacks a batch
and delivers each message to its subscriptions as if it had come alone (same key, type, order, ledger entry).
"""

from __future__ import annotations

import itertools
import logging
import os
import socket
import threading
import time
from collections import defaultdict
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any, Callable, Iterator, TypeVar

import msgspec
import zenoh

from bridge import messages as m
from bridge import trust
from bridge.deployment import Deployment
from bridge.keys import Keys
from bridge.throttle import EventThrottle

if TYPE_CHECKING:
    from bridge.clock import Clock

log = logging.getLogger(__name__)

M = TypeVar("M", bound=m.Msg)
Callback = Callable[[Any, str], None]
_DEPLOYMENT: Any = object()  # max_skew_s default: the deployment's, for a node of a testbed instance
UNGUARDED = (m.Clock, m.ClockRequest)  # the clock's own protocol: a jump in time is what a clock message is for
BATCH_MAX_ENTRIES = 4096  # messages in one batch (a put flushes at this many); more in a received one: refused
CACHE_MAX = 1 << 14  # entries a per-key lookup cache keeps (keys of this rig, or subscription sets) before it restarts
BATCH_MAX_BYTES = 16 << 20  # a received batch's size limit (each message in it is bounded by its own type too)
_batch_decoder = msgspec.json.Decoder(list[tuple[str, int, msgspec.Raw]])


def _attachment(sample: zenoh.Sample) -> tuple[str, str, int]:
    """(instance, publisher, seq) of a testbed put; ("", "", 0) for a put without one (a foreign Zenoh client)."""
    att = sample.attachment
    if att is None:
        return "", "", 0
    inst, _, rest = att.to_bytes().decode("utf-8", "replace").partition("|")
    pub, _, seq = rest.rpartition("|")
    return inst, pub, int(seq) if seq.isdigit() else 0


class Node:
    """One named participant of the testbed on one rig's key space.

    Its life: constructed with its clock (`clock=`, a factory given the node), its subscriptions declared, then
    `start()` (in fast mode the clock's delivery ledger answers from then on, so the clock master never counts a
    node that is not yet listening), run until a stop event, `close()`."""

    def __init__(self, name: str, deployment: Deployment | None = None, rig: str = "rig1",
                 heartbeat_s: float = 1.0, session: zenoh.Session | None = None,
                 clock: "Callable[[Node], Clock] | None" = None, max_skew_s: float | None = _DEPLOYMENT) -> None:
        """`clock`: builds this node's clock (e.g. `clock_factory(fast)`); None: the wall clock. `max_skew_s`: the
        time guard (None: off, for tools that read old data)."""
        self.name = name
        self.keys = Keys(rig)
        self.deployment = deployment or Deployment()
        self.instance = self.deployment.instance
        if max_skew_s is _DEPLOYMENT:
            max_skew_s = self.deployment.max_skew_s if self.instance else None
        self.max_skew_s = max_skew_s
        self._own_session = session is None
        self.session = session if session is not None else self.deployment.open()
        self.counters: dict[str, float] = defaultdict(float)
        self.published: dict[str, int] = defaultdict(int)  # per key: what this node has put
        # per (subscription, key): publisher -> sequence number of the last message handled
        self._handled: dict[tuple[int, str], dict[str, int]] = {}
        self._extra_handled: dict[str, dict[str, int]] = {}  # ledger entries not on the bus (the EM link's records)
        for c in ("msgs_in", "msgs_out", "decode_errors", "publish_refused", "callback_errors", "loop_overruns"):
            self.counters[c] = 0.0
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._subscribers: list[Any] = []
        self._typed_exprs: list[zenoh.KeyExpr | None] = []  # by subscription id; None once unsubscribed
        self._sids_of_key: dict[str, list[int]] = {}  # key -> the typed subscriptions matching it (see _sids)
        self._sid_of: dict[int, int] = {}  # id(subscriber) -> subscription id
        # Batches (fast mode): every subscription, by id, as the batch unpacker delivers to it
        self._deliver: dict[int, tuple[zenoh.KeyExpr, Callable[[str, str, str, int, bytes], None]]] = {}
        self._routes: dict[str, tuple[list[Callable[[str, str, str, int, bytes], None]], list[int]]] = {}  # key ->
        # (its deliveries, the ledger's subscription ids among them)
        self._batch_sub: Any = None
        self._batch_prefix = self.keys.batch("")
        self._local = threading.local()  # this thread's open batch, if any
        # Never held across a put: a receiving thread must not wait on a put blocked by a congested peer
        self._sub_lock = threading.Lock()
        self._pub_lock = threading.RLock()  # reentrant: a local subscriber may publish from inside a put
        self._refusals = EventThrottle(self)  # one event per counter and key a second, the rest counted
        # key -> the node names whose messages this node takes there (only a testbed instance's nodes check)
        self._senders = trust.senders(self.keys.root) if self.instance else {}
        self._started = time.monotonic()
        self._closed = threading.Event()
        self._attach_lock = threading.Lock()
        self._running = False
        self._progress = threading.Condition()  # notified when messages count as handled (wait_handled)
        self._progress_waiters = 0
        self._changes = itertools.count(1)
        self._generation = 0  # a new value whenever the ledger may have changed (see ledger_generation)
        self._raw_sid = 0  # raw subscriptions take ids below 0: they are in no ledger
        self.clock: Clock | None = None
        if clock is not None:
            made = clock(self)  # a bridge.clock clock attaches itself; anything else with now() is attached here
            if self.clock is None:
                self.attach_clock(made)
        self._token = self.session.liveliness().declare_token(self.keys.alive(name, self.instance))
        self._heartbeat_s = heartbeat_s
        self._hb = threading.Thread(target=self._heartbeat_loop, name=f"{name}-heartbeat", daemon=True)
        self._hb.start()

    def start(self) -> "Node":
        """Ready: this node's subscriptions are in place. Starts its clock (a fast-mode clock's delivery ledger
        answers the master from now on). Idempotent."""
        with self._attach_lock:
            if self._running:
                return self
            self._running = True
        start = getattr(self.clock, "start", None)
        if start is not None:
            start()
        return self

    # --- time ---------------------------------------------------------------------------------------------------

    def attach_clock(self, clock: "Clock") -> None:
        """Make `clock` this node's one clock; a second attach is a bug (two time bases in one node)."""
        with self._attach_lock:
            if self.clock is not None:
                raise RuntimeError(f"node {self.name} already has a clock ({type(self.clock).__name__})")
            self.clock = clock

    def now(self) -> float:
        """Testbed time by this node's clock (Unix time when none was attached)."""
        clock = self.clock
        return time.time() if clock is None else clock.now()

    # --- publish / subscribe ------------------------------------------------------------------------------------

    def publisher(self, key: str) -> zenoh.Publisher:
        """This node's publisher on `key`, declared on first use (reliable; blocks rather than drops when a link is
        congested)."""
        pub = self._publishers.get(key)
        if pub is None:
            with self._pub_lock:
                pub = self._publishers.get(key)
                if pub is None:
                    pub = self.session.declare_publisher(
                        key, congestion_control=zenoh.CongestionControl.BLOCK,
                        encoding=zenoh.Encoding.APPLICATION_JSON)
                    self._publishers[key] = pub
        return pub

    def publish(self, key: str, msg: m.Msg) -> None:
        """Publish `msg` on `key`, with this node's instance, name and per-key sequence number attached. An invalid
        message (see bridge.messages.encode) is not published but counted and reported: a node never sends what it
        would refuse. A caller that must tell someone (an operator's form) checks with `m.encode` first. Inside a
        `batch()` of this thread the message waits for the batch's put."""
        try:
            payload = m.encode(msg)
        except m.InvalidMessage as exc:
            self._refused(key, msg, exc)
            return
        self.counters["msgs_out"] += 1
        entries = getattr(self._local, "batch", None)
        if entries is not None:
            entries.append((key, payload))
            if len(entries) >= BATCH_MAX_ENTRIES:
                self.flush()
            return
        try:
            pub = self.publisher(key)
            with self._pub_lock:  # the sequence number and the put in one order, whichever thread publishes
                seq = self.published[key] + 1
                pub.put(payload, attachment=f"{self.instance}|{self.name}|{seq}".encode())
                self.published[key] = seq
                self._changed()
        except zenoh.ZError:
            self._dropped_at_close()
            return
        self.counters["puts"] += 1

    def _dropped_at_close(self) -> None:
        """In an `except zenoh.ZError` around a put: one that failed because `close()` is undeclaring this node's
        publishers (a handler still running as the node stops: the encoder finishing its frame) loses only what it
        put, counted as `dropped_at_close`; any other failure is raised."""
        if not self._closed.is_set():
            raise
        self.counters["dropped_at_close"] += 1

    @contextmanager
    def batch(self) -> Iterator[None]:
        """Fast mode: what this thread publishes inside goes out as one put on `batch/<node>` (at the end, or at
        each `flush()`), each message with its own key and sequence number; every Node unpacks it and delivers each
        message to its subscriptions as if it had come on its own key. Subscribers see the same keys, types and
        order per key; the bus carries one put instead of dozens. Nested: the outermost batch puts."""
        if getattr(self._local, "batch", None) is not None:
            yield
            return
        self._local.batch = []
        self.publisher(self.keys.batch(self.name))  # declared before the first put (see rig.node)
        try:
            yield
        finally:
            self.flush()
            self._local.batch = None

    def batch_length(self) -> int:
        """How many messages this thread's open batch holds (0 if none is open)."""
        return len(getattr(self._local, "batch", None) or ())

    def rewind_batch(self, length: int) -> None:
        """Drop what this thread's open batch took after its first `length` messages (the fast rig undoing steps
        it had computed ahead, bridge/clock.py): they were never put."""
        entries = getattr(self._local, "batch", None)
        if entries is not None and len(entries) > length:
            self.counters["msgs_out"] -= len(entries) - length
            del entries[length:]

    def guard_flush(self, guard: Callable[[], None] | None) -> None:
        """Call `guard()` before this thread's open batch is next put (None: no longer): the fast clock master's
        settle still running beside the rig's steps ends before they go out."""
        self._local.guard = guard

    def flush(self) -> None:
        """Put this thread's open batch now (the clock master does before it waits for the ledgers)."""
        entries = getattr(self._local, "batch", None)
        if not entries:
            return
        guard = getattr(self._local, "guard", None)
        if guard is not None:
            guard()
        self._local.batch = []
        try:
            pub = self.publisher(self.keys.batch(self.name))
            with self._pub_lock:  # sequence numbers in put order, as for a single put
                body = []
                for key, payload in entries:
                    seq = self.published[key] + 1
                    self.published[key] = seq
                    body.append((key, seq, msgspec.Raw(payload)))
                pub.put(msgspec.json.encode(body), attachment=f"{self.instance}|{self.name}|0".encode())
                self._changed()
        except zenoh.ZError:
            self._dropped_at_close()
            return
        self.counters["batches_out"] += 1
        self.counters["puts"] += 1

    def _refuse_foreign(self, key: str, inst: str, publisher: str) -> bool:
        if self.instance and inst and inst != self.instance:
            self._refuse("foreign_refused", key, f"message of testbed instance {inst} (node {publisher}) "
                         f"on {key} refused: this is instance {self.instance}", instance=inst, publisher=publisher)
            return True
        return False

    def _on_batch(self, sample: zenoh.Sample) -> None:
        """Unpack a batch and deliver each message to the subscriptions whose key expression it matches; what
        the handlers publish goes out as one batch, before any of the batch's messages counts as handled."""
        k = str(sample.key_expr)
        inst, publisher, _seq = _attachment(sample)
        if not publisher or self._refuse_foreign(k, inst, publisher):
            return
        data = sample.payload.to_bytes()
        try:
            if len(data) > BATCH_MAX_BYTES:
                raise msgspec.DecodeError(f"batch of {len(data)} bytes (limit {BATCH_MAX_BYTES})")
            try:
                body = _batch_decoder.decode(data)
            except RecursionError:  # a message in it nested past the decoder's recursion limit
                raise msgspec.DecodeError("a batched message nested too deep to decode") from None
            if len(body) > BATCH_MAX_ENTRIES:
                raise msgspec.DecodeError(f"batch of {len(body)} messages (limit {BATCH_MAX_ENTRIES})")
        except msgspec.DecodeError as exc:
            self._refuse("decode_errors", k, f"undecodable batch on {k}: {exc}", kind="decode_error")
            return
        done: list[tuple[str, int, list[int]]] = []
        routes = self._routes
        with self.batch():
            for key, seq, raw in body:
                route = routes.get(key)
                if route is None:
                    route = self._route(key)
                if route[0]:
                    payload = bytes(raw)
                    for deliver in route[0]:
                        deliver(key, "", publisher, -1, payload)  # handled marks after the flush, below
                    done.append((key, seq, route[1]))
        for key, seq, sids in done:
            for sid in sids:
                seen = self._handled.setdefault((sid, key), {})
                seen[publisher] = max(seq, seen.get(publisher, 0))
        self._progressed()

    def _route(self, key: str) -> tuple[list[Callable[[str, str, str, int, bytes], None]], list[int]]:
        """Where a batch's message on `key` goes (cached per key): nowhere for a key outside this rig's space."""
        try:
            if not key.startswith(self.keys.root) or key.startswith(self._batch_prefix):
                raise zenoh.ZError("not a key of this rig")
            ke = zenoh.KeyExpr(key)
        except zenoh.ZError as exc:
            self._refuse("decode_errors", "batch", f"batched message on {key!r:.200} refused: {exc}",
                         kind="decode_error")
            return [], []
        with self._sub_lock:
            hits = [(sid, deliver) for sid, (expr, deliver) in self._deliver.items() if expr.intersects(ke)]
            route = self._routes[key] = ([d for _s, d in hits], [s for s, _d in hits if s >= 0])
        return route

    def _register(self, sid: int, key: str, deliver: Callable[[str, str, str, int, bytes], None]) -> None:
        with self._sub_lock:
            self._deliver[sid] = (zenoh.KeyExpr(key), deliver)
            self._routes = {}
            if self._batch_sub is None:
                self._batch_sub = self.session.declare_subscriber(self.keys.batch("*"), self._on_batch)

    def subscribe(self, key: str, callback: Callback, msg_type: type[m.Msg] | None = None) -> Any:
        """Call `callback(msg, key)` for each message on `key` that decodes as `msg_type` (None: any message)."""

        sid = len(self._typed_exprs)

        def deliver(k: str, inst: str, publisher: str, seq: int, payload: bytes) -> None:
            try:
                if self._refuse_foreign(k, inst, publisher):
                    return
                try:
                    msg = m.decode(payload, msg_type)
                except m.DecodeError as exc:
                    self._refuse("decode_errors", k, f"undecodable payload on {k}: {exc}", kind="decode_error")
                    return
                names = self._senders.get(k)
                if names is not None and not trust.accepted(publisher, names, msg):
                    self._refuse("sender_refused", k, f"{type(msg).__name__} on {k} from "
                                 f"{publisher or 'no named sender'} refused: only {', '.join(names)} may publish "
                                 "there", publisher=publisher)
                    return
                if self.max_skew_s is not None and not isinstance(msg, UNGUARDED):
                    skew = msg.t - self.now()
                    if abs(skew) > self.max_skew_s:
                        kind = "future_refused" if skew > 0 else "stale_refused"
                        self._refuse(kind, k, f"{type(msg).__name__} on {k} from {publisher or '?'} stamped "
                                     f"t={msg.t:.3f} s refused: {abs(skew):.3f} s {'ahead of' if skew > 0 else 'behind'} "
                                     f"this node's clock (limit {self.max_skew_s:g} s)", t=msg.t, skew_s=skew)
                        return
                self.counters["msgs_in"] += 1
                try:
                    callback(msg, k)
                except Exception:  # a bug in one handler must not kill the subscriber
                    self.counters["callback_errors"] += 1
                    log.exception("%s: handler for %s failed", self.name, k)
            finally:
                if publisher and seq >= 0:
                    seen = self._handled.setdefault((sid, k), {})
                    seen[publisher] = max(seq, seen.get(publisher, 0))
                    self._progressed()

        def on_sample(sample: zenoh.Sample) -> None:
            k = str(sample.key_expr)
            if k.startswith(self._batch_prefix):  # unpacked by _on_batch
                return
            deliver(k, *_attachment(sample), sample.payload.to_bytes())

        sub = self.session.declare_subscriber(key, on_sample)
        self._subscribers.append(sub)
        self._typed_exprs.append(zenoh.KeyExpr(key))
        self._sids_of_key = {}
        self._changed()
        self._sid_of[id(sub)] = sid
        self._register(sid, key, deliver)
        self._seed_handled(sid)
        return sub

    def _seed_handled(self, sid: int) -> None:
        """A subscription declared mid-run (a procedure's, as it starts) is owed nothing its node had already handled
        on its keys before it existed: it starts from the node's handled marks, so the fast clock's master does not
        wait for messages that can never come to it."""
        expr = self._typed_exprs[sid]
        for (other, k), seen in list(self._handled.items()):
            if other != sid and expr is not None and expr.intersects(zenoh.KeyExpr(k)):
                mine = self._handled.setdefault((sid, k), {})
                for publisher, n in list(seen.items()):
                    mine[publisher] = max(n, mine.get(publisher, 0))
        self._changed()

    def expect_senders(self, key: str, names: tuple[str, ...]) -> None:
        """Take messages on `key` only from the nodes `names` (the fast clock's declared participants)."""
        self._senders[key] = tuple(names)

    def handled_extra(self, key: str, publisher: str, n: int = 1) -> None:
        """Count `n` items from `publisher` handled on a ledger entry that is not a bus key (fast mode's
        accounting of the EM link's records, which travel over CAN or serial, not Zenoh)."""
        with self._attach_lock:
            seen = self._extra_handled.setdefault(key, {})
            seen[publisher] = seen.get(publisher, 0) + n
        self._progressed()

    def _changed(self) -> None:
        self._generation = next(self._changes)  # atomic: never a value a reader has already seen

    def ledger_generation(self) -> int:
        """A value that differs from every earlier one once this node's ledger may have changed (a message handled
        or put, a subscription declared or undeclared): the fast clock's ledger answer is reused while it holds."""
        return self._generation

    def _progressed(self) -> None:
        self._changed()
        if self._progress_waiters:
            with self._progress:
                self._progress.notify_all()

    def _owes(self, expect: dict[str, dict[str, int]], unheard: bool) -> bool:
        """Whether a message in `expect` (key -> publisher -> how many it has put) on a key this node subscribes
        to is not yet handled. With `unheard` False only publishers already heard on that key count: what one put
        before this node listened never comes (the clock master writes it off)."""
        for key, pubs in expect.items():
            extra = self._extra_handled.get(key)
            if extra is not None:
                if any(extra.get(p, 0 if unheard else n) < n for p, n in pubs.items()):
                    return True
                continue
            for sid in self._sids(key):
                seen = self._handled.get((sid, key))
                if seen is None:
                    if unheard and any(n > 0 for n in pubs.values()):
                        return True
                elif any(seen.get(p, 0 if unheard else n) < n for p, n in pubs.items()):
                    return True
        return False

    def _sids(self, key: str) -> list[int]:
        """The typed subscriptions (ledger ids) whose key expression matches `key`, remembered until one is
        declared or undeclared: every ledger answer asks it for every key."""
        cache = self._sids_of_key  # replaced, not cleared, when the subscriptions change
        sids = cache.get(key)
        if sids is None:
            ke = zenoh.KeyExpr(key)
            sids = [i for i, e in enumerate(self._typed_exprs) if e is not None and e.intersects(ke)]
            if len(cache) < CACHE_MAX:
                cache[key] = sids
        return sids

    def wait_handled(self, expect: dict[str, dict[str, int]], timeout_s: float, unheard: bool = False) -> bool:
        """Block until this node has handled `expect` (see _owes), at most `timeout_s`; False on time-out."""
        end = time.monotonic() + timeout_s
        with self._progress:
            self._progress_waiters += 1
            try:
                while self._owes(expect, unheard):
                    left = end - time.monotonic()
                    if left <= 0:
                        return False
                    self._progress.wait(left)  # woken by each message handled (_progressed)
                return True
            finally:
                self._progress_waiters -= 1

    def sent_extra(self, key: str, n: int = 1) -> None:
        """Count `n` items put on a ledger entry that is not a bus key (see handled_extra)."""
        with self._pub_lock:
            self.published[key] += n
        self._changed()

    def ledger(self) -> tuple[dict[str, dict[str, int]], dict[str, int], list[str]]:
        """(handled, published, subscriptions) as fast mode's clock master needs them: handled per key and
        publisher is the least over this node's subscriptions matching the key (each must have handled it).
        Read handled before published: a handler publishes before its message counts as handled, so whatever a
        handled message caused is in `published`."""
        raw = {k: dict(v) for k, v in list(self._handled.items())}
        extra = {k: dict(v) for k, v in list(self._extra_handled.items())}
        with self._pub_lock:
            published = dict(self.published)
        handled: dict[str, dict[str, int]] = {}
        for (_sid, key) in raw:
            if key in handled:
                continue
            subs = self._sids(key)
            if not subs:  # every subscription that heard it is gone (a procedure's run ended)
                continue
            pubs = set().union(*(raw.get((i, key), {}).keys() for i in subs))
            handled[key] = {p: min(raw.get((i, key), {}).get(p, 0) for i in subs) for p in pubs}
        handled.update(extra)
        subscriptions = [str(e) for e in self._typed_exprs if e is not None] + list(extra)
        return handled, published, subscriptions

    def subscribe_raw(self, key: str, callback: Callable[[str, bytes], None]) -> Any:
        """Call `callback(key, payload)` with undecoded payloads (the recorder keeps bytes as they came); a batch's
        messages come one by one, each on its own key."""

        def deliver(k: str, _inst: str, _publisher: str, _seq: int, payload: bytes) -> None:
            self.counters["msgs_in"] += 1
            try:
                callback(k, payload)
            except Exception:
                self.counters["callback_errors"] += 1
                log.exception("%s: raw handler failed", self.name)

        def on_sample(sample: zenoh.Sample) -> None:
            k = str(sample.key_expr)
            if not k.startswith(self._batch_prefix):
                deliver(k, "", "", 0, sample.payload.to_bytes())

        sub = self.session.declare_subscriber(key, on_sample)
        self._subscribers.append(sub)
        self._raw_sid -= 1
        self._sid_of[id(sub)] = self._raw_sid
        self._register(self._raw_sid, key, deliver)
        return sub

    def unsubscribe(self, sub: Any) -> None:
        """Undeclare one subscriber returned by subscribe/subscribe_raw (a procedure run ends, the node lives on)."""
        if sub in self._subscribers:
            self._subscribers.remove(sub)
            sid = self._sid_of.pop(id(sub), None)
            if sid is not None:
                if sid >= 0:  # out of the delivery ledger: nothing more is owed to it
                    self._typed_exprs[sid] = None
                    self._sids_of_key = {}
                    self._changed()
                with self._sub_lock:
                    self._deliver.pop(sid, None)
                    self._routes = {}
            sub.undeclare()

    def _refused(self, key: str, msg: m.Msg, exc: Exception) -> None:
        if isinstance(msg, m.SessionEvent):  # an invalid event is only logged: its report could fail the same way
            self.counters["publish_refused"] += 1
            log.warning("%s: not publishing an invalid event on %s: %s", self.name, key, exc)
            return
        self._refuse("publish_refused", key, f"not published on {key}: {exc}"[:1000])

    def _refuse(self, counter: str, key: str, text: str, kind: str | None = None, **data: Any) -> None:
        """Count a refused message; report it as an event (`kind`, default the counter's name) at most once a
        second per counter and key."""
        self.counters[counter] += 1
        self._refusals.event("warning", kind or counter, text, per=counter + key, key=key, **data)

    # --- peers ----------------------------------------------------------------------------------------------------

    def watch_peers(self, callback: Callable[[str, bool], None] | None = None) -> Any:
        """Follow the liveliness tokens of this rig (those already up included): `callback(name, alive)` for each
        node of this testbed instance or a standalone tool. A token of another instance (a second testbed on this
        bus, a node left over from a dead one) is refused: counted in `foreign_refused` and reported as an event,
        never taken for one of this testbed's nodes. A node of no instance hears every token."""

        def on_token(sample: zenoh.Sample) -> None:
            name, inst = self.keys.alive_parts(str(sample.key_expr))
            up = sample.kind != zenoh.SampleKind.DELETE
            if self.instance and inst and inst != self.instance:
                if up:
                    self._refuse("foreign_refused", self.keys.alive(name, inst),
                                 f"node {name} of testbed instance {inst} refused: this is instance {self.instance} "
                                 "(a second testbed on this bus, or a node left over from a dead one)",
                                 instance=inst, node_name=name)
                return
            if callback is not None:
                callback(name, up)

        sub = self.session.liveliness().declare_subscriber(self.keys.alive("*", "*"), on_token, history=True)
        self._subscribers.append(sub)
        return sub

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
        for sub in list(self._subscribers) + ([self._batch_sub] if self._batch_sub is not None else []):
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
