"""The session recorder: every message on the rig's key space into MCAP segment files, without ever blocking the bus,
never overwriting a file, and surviving the disk.

The Zenoh callback only appends (key, payload, arrival time) to a bounded in-memory queue (the arrival time is
testbed time by the node's clock: MCAP `log_time`; the message's own `t` is its `publish_time`); one writer thread drains
it into the SessionWriter. If the disk falls behind and the queue fills, new messages are dropped, counted per
topic, logged as errors and published as a SessionEvent (at most once a second) -- the bus and every other node
carry on. A recorder started on a session file that exists (restarted after a crash, a SIGKILL, a supervisor
restart) continues the session in the next segment file (`s1.seg2.mcap`, same `session_id`), never reopening an
earlier one. A disk fault (disk full, file-size limit, I/O error) is an `error` event naming it; the segment is cut
back to its last whole chunk (sessions/writer.py), messages queue (and, once the queue is full, are dropped and
counted) while the disk is unusable, and recording resumes in a new segment as soon as there is room again. Free
space is watched: a `warning` event when less than ten minutes at the measured rate is left. The node's heartbeat
carries `recorded`, `dropped`, `refused`, `queue_depth`, `undecodable`, `segment` and `disk_free_mb`.
"""

from __future__ import annotations

import errno
import json
import logging
import os
import shlex
import shutil
import socket
import subprocess
import sys
import threading
import time
import uuid
from collections import Counter, deque
from pathlib import Path
from typing import Any, Callable

from bridge.node import Node
from rig.em import fsw_metadata
from sessions.scan import head_metadata
from sessions.session_file import segment_indexes, segment_path
from sessions.writer import SessionWriter, WriteStats, seal

log = logging.getLogger(__name__)
ROOT = Path(__file__).resolve().parents[1]
RESUME_FREE_BYTES = 1 << 20      # free space a new segment waits for after a disk fault
WARN_HORIZON_S = 600.0           # warn when less than this much recording time is left on the disk
WARN_FREE_BYTES = 64 << 20       # ... or less than this, whatever the rate
Events = Callable[[str, str, str, dict], None]  # severity, kind, text, data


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


def disk_fault(exc: BaseException) -> str:
    """An operator's name for a failed write."""
    if isinstance(exc, OSError):
        names = {errno.ENOSPC: "disk full", errno.EFBIG: "file-size limit reached (EFBIG)",
                 errno.EDQUOT: "disk quota exceeded", errno.EROFS: "recordings folder is read-only",
                 errno.EACCES: "recordings folder not writable", errno.EIO: "I/O error on the recordings disk"}
        return f"{names.get(exc.errno, exc.strerror or 'write failed')} ({os.strerror(exc.errno or 0)})"
    return f"writer failure ({type(exc).__name__}: {exc})"


def free_bytes(folder: Path) -> int:
    try:
        return shutil.disk_usage(folder).free
    except OSError:
        return 0


class Recorder:
    """A bounded queue in front of a SessionWriter, drained by its own thread; after a disk fault, `reopen` (if
    given) opens the next segment once the disk has room."""

    def __init__(self, writer: SessionWriter, queue_max: int = 500_000,
                 on_drop: Callable[[int, Counter], None] | None = None, events: Events | None = None,
                 reopen: Callable[[], SessionWriter] | None = None, clock: Callable[[], float] = time.time) -> None:
        self.writer: SessionWriter | None = writer
        self._clock = clock
        self.queue_max = queue_max
        self._q: deque[tuple[str, bytes, int]] = deque()
        self._drop_lock = threading.Lock()
        self.dropped: Counter = Counter()
        self.dropped_total = 0
        self._reported_drops = 0
        self._reported_refusals = 0
        self._on_drop = on_drop
        self._events = events or (lambda severity, kind, text, data: None)
        self._reopen = reopen
        self.finished: list[WriteStats] = []  # segments closed or abandoned during this run
        self.faults: list[str] = []
        self._unsealed: list[tuple[Path, dict[str, dict[str, str]]]] = []  # cut-back segments awaiting a summary
        self.folder = writer.path.parent
        self._next_try = 0.0
        self._warned_at = -1e9
        self._rate: deque[tuple[float, int]] = deque(maxlen=30)
        self._bytes_done = 0  # of segments already finished in this run
        self.free_mb = free_bytes(self.folder) / 1e6
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="recorder-writer", daemon=True)
        # The drop reports come from their own thread: a hung disk stalls the writer thread, not the warning.
        self._monitor = threading.Thread(target=self._watch, name="recorder-monitor", daemon=True)

    def start(self) -> "Recorder":
        self._thread.start()
        self._monitor.start()
        return self

    def offer(self, key: str, payload: bytes) -> None:
        """The subscriber callback: enqueue and return at once; drop (and count) if the queue is full."""
        if self._stop.is_set():  # the session has ended: later arrivals are not part of it
            return
        if len(self._q) < self.queue_max:
            self._q.append((key, payload, round(self._clock() * 1e9)))
            return
        self._drop(Counter({key: 1}))

    def _drop(self, by_topic: Counter) -> None:
        with self._drop_lock:
            self.dropped.update(by_topic)
            self.dropped_total += sum(by_topic.values())

    @property
    def depth(self) -> int:
        return len(self._q)

    def _stats(self) -> list[WriteStats]:
        """Every segment's counts of this run (the writer thread may swap the writer meanwhile: read it once)."""
        w = self.writer
        return list(self.finished) + ([w.stats] if w is not None else [])

    def _totals(self, attr: str) -> int:
        return sum(getattr(st, attr) for st in self._stats())

    @property
    def written(self) -> int:
        return self._totals("written")

    @property
    def refused(self) -> int:
        return self._totals("refused")

    @property
    def undecodable(self) -> int:
        return self._totals("undecodable")

    def written_by_topic(self) -> Counter:
        out: Counter = Counter()
        for st in self._stats():
            out.update(st.by_topic)
        return out

    def account(self) -> dict[str, str]:
        """The `recorder` metadata record: this run's totals so far, over every segment it wrote."""
        values = {"written": self.written, "undecodable": self.undecodable, "refused": self.refused,
                  "dropped": self.dropped_total, "dropped_by_topic": dict(self.dropped),
                  "written_by_topic": dict(self.written_by_topic()), "disk_faults": self.faults}
        return {k: json.dumps(v) for k, v in values.items()}

    def _run(self) -> None:
        while True:
            stopping = self._stop.is_set()
            if self.writer is None:
                if stopping or not self._resume():
                    if stopping:
                        return
                    self._stop.wait(0.2)
                continue
            w = self.writer
            try:
                for _ in range(len(self._q)):
                    key, payload, ns = self._q.popleft()
                    w.write(key, payload, ns)
                w.maybe_flush()
            except Exception as exc:  # a full or failing disk (the writer itself refuses bad messages)
                self._fault(exc)
                continue
            if stopping and not self._q:
                return
            if not self._q:
                self._stop.wait(0.01)

    def _fault(self, exc: BaseException) -> None:
        """Cut the segment back to its last whole chunk, count what it loses, say what happened."""
        w, self.writer = self.writer, None
        lost = w.abandon()
        self._drop(lost)
        self._bytes_done += w.bytes_written
        self.finished.append(w.stats)
        reason = disk_fault(exc)
        self.faults.append(reason)
        self._unsealed.append((w.path, {"recorder": {**self.account(), "disk_fault": reason}}))
        self._seal_pending()
        self._next_try = time.monotonic() + 1.0
        log.error("recorder: %s: %s", w.path, reason)
        self._events("error", "recorder_disk_fault",
                     f"recording stopped: {reason}; {w.path.name} ends at its last whole chunk "
                     f"({w.stats.written} messages kept, {sum(lost.values())} lost); recording resumes in a new "
                     f"segment when the disk has room. The testbed keeps running.",
                     {"path": str(w.path), "kept": w.stats.written, "lost": sum(lost.values()), "reason": reason})

    def _seal_pending(self) -> None:
        """Give the cut-back segments their summary, as soon as the disk takes it."""
        self._unsealed = [(path, meta) for path, meta in self._unsealed if not seal(path, meta)]

    def _resume(self) -> bool:
        """After a fault: the next segment, once a second at most and once the disk has room."""
        if self._reopen is None or time.monotonic() < self._next_try:
            return False
        self._next_try = time.monotonic() + 1.0
        if free_bytes(self.folder) < RESUME_FREE_BYTES:
            return False
        self._seal_pending()
        try:
            self.writer = self._reopen()
        except OSError as exc:
            log.warning("recorder: no new segment yet: %s", disk_fault(exc))
            return False
        self._events("info", "recorder_resumed", f"recording resumed in {self.writer.path.name}",
                     {"path": str(self.writer.path)})
        return True

    def _watch(self) -> None:
        while not self._stop.wait(1.0):
            if self.dropped_total != self._reported_drops:
                self._report_drops()
            if self.refused != self._reported_refusals:
                self._report_refusals()
            self._watch_space()

    def _report_drops(self) -> None:
        with self._drop_lock:
            new = self.dropped_total - self._reported_drops
            self._reported_drops = self.dropped_total
            snapshot = Counter(self.dropped)
        why = self.faults[-1] if self.writer is None and self.faults else "falling behind the bus"
        log.error("RECORDER DROPPING (%s): %d message(s) in the last second (%d in total); queue %d/%d",
                  why, new, self.dropped_total, len(self._q), self.queue_max)
        if self._on_drop is not None:
            self._on_drop(new, snapshot)

    def _report_refusals(self) -> None:
        total = self.refused
        new, self._reported_refusals = total - self._reported_refusals, total
        last = next((st.last_refusal for st in self._stats()[::-1] if st.last_refusal), "")
        self._events("warning", "recorder_refused",
                     f"{new} message(s) the recording cannot hold as testbed messages, kept wrapped on "
                     f"tsat.Undecodable: {last}", {"refused_total": total})

    def _watch_space(self) -> None:
        """Warn early: less than WARN_HORIZON_S of recording at the measured rate left, or WARN_FREE_BYTES."""
        now = time.monotonic()
        w = self.writer
        written = (w.bytes_written if w is not None else 0) + self._bytes_done
        self._rate.append((now, written))
        free = free_bytes(self.folder)
        t0, b0 = self._rate[0]
        rate = max(0.0, (written - b0) / (now - t0)) if now > t0 else 0.0
        self.free_mb = free / 1e6
        if (free < WARN_FREE_BYTES or free < rate * WARN_HORIZON_S) and now - self._warned_at > 60.0:
            self._warned_at = now
            left = f"{free / rate / 60:.1f} min at {rate / 1e3:.0f} kB/s" if rate > 0 else "rate not yet known"
            self._events("warning", "recorder_low_space",
                         f"recordings disk low: {free / 1e6:.1f} MB free in {self.folder} ({left})",
                         {"free_bytes": free, "rate_bytes_s": rate})

    def close(self, final_metadata: dict[str, dict[str, Any]] | None = None) -> WriteStats:
        """Drain what is queued, then finish the segment (index and summary); what is still queued with no disk to
        write it to is dropped and counted."""
        self._stop.set()
        self._thread.join()
        self._monitor.join()
        if self._q:
            self._drop(Counter(k for k, _p, _n in self._q))
            self._q.clear()
        if self.dropped_total != self._reported_drops:
            self._report_drops()
        if self.refused != self._reported_refusals:
            self._report_refusals()
        self._seal_pending()
        if self.writer is None:
            return self.finished[-1]
        w = self.writer
        meta = dict(final_metadata or {})
        meta["recorder"] = self.account()
        try:
            return w.close(meta)
        except Exception as exc:
            self.writer = w
            self._fault(exc)
            return w.stats


def _session_id(base: Path, indexes: list[int]) -> str:
    """The id of the session whose segments exist (read from the first readable one), or a new one."""
    for i in indexes:
        found = (head_metadata(segment_path(base, i), "segment") or {}).get("session_id")
        if found:
            return found
    return uuid.uuid4().hex


def record(node: Node, out: Path, meta: dict[str, dict[str, str]], stop: threading.Event,
           duration_s: float | None = None, flush_every_s: float = 0.5, queue_max: int = 500_000) -> dict[str, Any]:
    """Record the node's rig until `stop` (or `duration_s` of wall time) into `out`, or into the session's next
    segment if `out` exists; returns what was written. Raises OSError if not even the first file can be created."""
    meta = dict(meta)
    indexes = segment_indexes(out)
    session_id = _session_id(out, indexes)
    session = {"rig": node.keys.rig, "host": socket.gethostname(), "started_unix": f"{time.time():.3f}",
               **meta.pop("session", {})}
    if "em_args" in meta.get("fsw", {}):  # the virtual EM's flight code and departures (rig/em/README.md)
        meta["fsw"] = {**meta["fsw"], **fsw_metadata(shlex.split(meta["fsw"]["em_args"]))}
    software = git_revision()
    next_index = [max(indexes, default=0) + 1]

    def open_segment() -> SessionWriter:
        while True:
            index = next_index[0]
            next_index[0] += 1
            path = segment_path(out, index)
            try:
                writer = SessionWriter(path, flush_every_s=flush_every_s)
            except FileExistsError:  # created meanwhile by someone else: never touched, take the next number
                continue
            try:
                writer.metadata("session", session)
                writer.metadata("software", software)
                writer.metadata("segment", {"session_id": session_id, "index": str(index), "first": out.name})
                for name, values in meta.items():
                    writer.metadata(name, values)
                writer.flush()
            except OSError as exc:
                writer.abandon()
                raise exc
            return writer

    def on_drop(new: int, by_topic: Counter) -> None:
        why = f" ({rec.faults[-1]})" if rec.writer is None and rec.faults else " (disk too slow)"
        node.event("error", "recorder_dropping",
                   f"recorder: {new} message(s) not written in the last second{why}",
                   dropped_total=sum(by_topic.values()), worst_topics=dict(by_topic.most_common(5)))

    def events(severity: str, kind: str, text: str, data: dict) -> None:
        node.event(severity, kind, text, **data)

    writer = open_segment()
    if writer.path != out:
        node.event("warning", "recorder_new_segment", f"{out.name} exists: the session continues in "
                   f"{writer.path.name} (a restarted recorder never reopens a file)", path=str(writer.path))
    rec = Recorder(writer, queue_max=queue_max, on_drop=on_drop, events=events, reopen=open_segment,
                   clock=node.now).start()
    node.subscribe_raw(node.keys.all, rec.offer)
    node.start()
    log.info("recording %s to %s", node.keys.all, writer.path)
    end = None if duration_s is None else time.monotonic() + duration_s
    while not stop.wait(0.25):
        node.counters.update(recorded=rec.written, dropped=rec.dropped_total, queue_depth=rec.depth,
                             undecodable=rec.undecodable, refused=rec.refused, disk_free_mb=round(rec.free_mb, 1),
                             segment=next_index[0] - 1)
        if end is not None and time.monotonic() >= end:
            break
    rec.close()
    result = {"path": str(writer.path), "session_id": session_id,
              "segments_written": next_index[0] - max(indexes, default=0) - 1, "written": rec.written, "dropped": rec.dropped_total,
              "dropped_by_topic": dict(rec.dropped),
              "refused": rec.refused, "undecodable": rec.undecodable, "by_topic": dict(rec.written_by_topic())}
    if rec.faults:
        result["disk_faults"] = rec.faults
    return result
