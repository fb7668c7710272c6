"""A node's events of one kind, at most one per interval: a 100 Hz stream of bad input must not flood the record or
the dashboard, and the event that does go out says how many of its kind were held back since the last one (the
node's counters keep every one). Rate-limited on the wall clock: flooding is about the log, not testbed time."""

from __future__ import annotations

import math
import threading
import time
from typing import TYPE_CHECKING, Any

from bridge import messages as m

if TYPE_CHECKING:
    from bridge.node import Node


class EventThrottle:
    """`event()` publishes through `node.event` unless one of the same bucket went out less than `every_s` ago."""

    def __init__(self, node: Node, every_s: float = 1.0) -> None:
        self.node, self.every_s = node, every_s
        self._lock = threading.Lock()
        self._last: dict[str, tuple[float, int]] = {}  # bucket -> (when the last went out, held back since)

    def event(self, severity: m.Severity, kind: str, text: str, per: str | None = None, **data: Any) -> bool:
        """Publish the event (True), or count it as held back (False). `per` splits a kind into buckets (one per
        key, say); by default each kind is one bucket."""
        bucket, now = per or kind, time.monotonic()
        with self._lock:
            last, held = self._last.get(bucket, (-math.inf, 0))
            if now - last < self.every_s:
                self._last[bucket] = (last, held + 1)
                return False
            self._last[bucket] = (now, 0)
        self.node.event(severity, kind, text, suppressed_since_last=held, **data)
        return True
