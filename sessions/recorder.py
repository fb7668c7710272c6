"""The session recorder: every message on the rig's key space into one MCAP file, without ever blocking the bus.

The Zenoh callback only appends (key, payload, arrival time) to a bounded in-memory queue; one writer thread drains
it into the SessionWriter. If the disk falls behind and the queue fills, new messages are dropped, counted per
topic, logged as errors and published as a SessionEvent (at most once a second) -- the bus and every other node
carry on. The node's heartbeat carries `recorded`, `dropped`, `queue_depth` and `undecodable`.
"""

from __future__ import annotations

import logging
import shlex
import socket
import subprocess
import sys
import threading
import time
from collections import Counter, deque
from pathlib import Path
from typing import Any, Callable

from bridge.node import Node
from rig.em.cli import fsw_metadata
from sessions.writer import SessionWriter, WriteStats

log = logging.getLogger(__name__)
ROOT = Path(__file__).resolve().parents[1]


def git_revision() -> dict[str, str]:
    """The software version recorded with every session: commit and whether the tree had local changes."""
    def git(*args: str) -> str:
        try:
            return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, timeout=5).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""
    rev = git("rev-parse", "HEAD") or "unknown"
    return {"git_revision": rev, "git_dirty": str(bool(git("status", "--porcelain", "--untracked-files=no"))).lower(),
            "python": sys.version.split()[0]}


class Recorder:
    """A bounded queue in front of a SessionWriter, drained by its own thread."""

    def __init__(self, writer: SessionWriter, queue_max: int = 500_000,
                 on_drop: Callable[[int, Counter], None] | None = None) -> None:
        self.writer = writer
        self.queue_max = queue_max
        self._q: deque[tuple[str, bytes, int]] = deque()
        self._drop_lock = threading.Lock()
        self.dropped: Counter = Counter()
        self.dropped_total = 0
        self._reported_drops = 0
        self._on_drop = on_drop
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="recorder-writer", daemon=True)
        # The drop reports come from their own thread: a hung disk stalls the writer thread, not the warning.
        self._monitor = threading.Thread(target=self._watch, name="recorder-monitor", daemon=True)
        self.error: BaseException | None = None

    def start(self) -> "Recorder":
        self._thread.start()
        self._monitor.start()
        return self

    def offer(self, key: str, payload: bytes) -> None:
        """The subscriber callback: enqueue and return at once; drop (and count) if the queue is full."""
        if self._stop.is_set():  # the session has ended: later arrivals are not part of it
            return
        if len(self._q) < self.queue_max:
            self._q.append((key, payload, time.time_ns()))
            return
        with self._drop_lock:
            self.dropped[key] += 1
            self.dropped_total += 1

    @property
    def depth(self) -> int:
        return len(self._q)

    def _run(self) -> None:
        w = self.writer
        try:
            while True:
                stopping = self._stop.is_set()
                for _ in range(len(self._q)):
                    key, payload, ns = self._q.popleft()
                    w.write(key, payload, ns)
                w.maybe_flush()
                if stopping and not self._q:
                    return
                if not self._q:
                    self._stop.wait(0.01)
        except BaseException as exc:  # a full or failing disk: say so; the callback keeps counting drops
            self.error = exc
            self.queue_max = 0
            log.exception("recorder: writing %s failed; every further message is dropped", w.path)

    def _watch(self) -> None:
        while not self._stop.wait(1.0):
            if self.dropped_total != self._reported_drops:
                self._report_drops()

    def _report_drops(self) -> None:
        with self._drop_lock:
            new = self.dropped_total - self._reported_drops
            self._reported_drops = self.dropped_total
            snapshot = Counter(self.dropped)
        log.error("RECORDER FALLING BEHIND: %d message(s) dropped in the last second (%d in total); queue %d/%d",
                  new, self.dropped_total, len(self._q), self.queue_max)
        if self._on_drop is not None:
            self._on_drop(new, snapshot)

    def close(self, final_metadata: dict[str, dict[str, Any]] | None = None) -> WriteStats:
        """Drain what is queued, then finish the file (index and summary)."""
        self._stop.set()
        self._thread.join()
        self._monitor.join()
        if self.dropped_total != self._reported_drops:
            self._report_drops()
        meta = dict(final_metadata or {})
        stats = self.writer.stats
        meta["recorder"] = {"written": stats.written, "undecodable": stats.undecodable,
                            "dropped": self.dropped_total, "dropped_by_topic": dict(self.dropped),
                            "written_by_topic": dict(stats.by_topic)}
        if self.error is not None:
            return stats
        return self.writer.close(meta)


def record(node: Node, out: Path, meta: dict[str, dict[str, str]], stop: threading.Event,
           duration_s: float | None = None, flush_every_s: float = 0.5, queue_max: int = 500_000) -> dict[str, Any]:
    """Record the node's rig until `stop` (or `duration_s` of wall time); returns what was written."""
    meta = dict(meta)
    writer = SessionWriter(out, flush_every_s=flush_every_s)
    session = {"rig": node.keys.rig, "host": socket.gethostname(), "started_unix": f"{time.time():.3f}",
               **meta.pop("session", {})}
    writer.metadata("session", session)
    writer.metadata("software", git_revision())
    if "em_args" in meta.get("fsw", {}):  # the virtual EM's flight code and departures (rig/em/README.md)
        meta["fsw"] = {**meta["fsw"], **fsw_metadata(shlex.split(meta["fsw"]["em_args"]))}
    for name, values in meta.items():
        writer.metadata(name, values)

    def on_drop(new: int, by_topic: Counter) -> None:
        node.event("error", "recorder_dropping",
                   f"recorder falling behind the bus: {new} message(s) not written in the last second",
                   dropped_total=sum(by_topic.values()), worst_topics=dict(by_topic.most_common(5)))

    rec = Recorder(writer, queue_max=queue_max, on_drop=on_drop).start()
    node.subscribe_raw(node.keys.all, rec.offer)
    log.info("recording %s to %s", node.keys.all, out)
    end = None if duration_s is None else time.monotonic() + duration_s
    while not stop.wait(0.25):
        node.counters.update(recorded=writer.stats.written, dropped=rec.dropped_total, queue_depth=rec.depth,
                             undecodable=writer.stats.undecodable)
        if end is not None and time.monotonic() >= end:
            break
        if rec.error is not None:
            break
    stats = rec.close()
    result = {"path": str(out), "written": stats.written, "dropped": rec.dropped_total,
              "undecodable": stats.undecodable, "by_topic": dict(stats.by_topic)}
    if rec.error is not None:
        result["error"] = str(rec.error)
    return result
