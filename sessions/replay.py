"""`hil replay`: a recorded session back on the bus, in its original timing or faster, marked `source=replay`.

Every testbed message is republished on its own key (moved to the rig given, so a replay can run beside a live rig
under another rig id), paced by the time the recorder received it divided by the speed: one time base for every
node (in a fast-mode session, nodes off the sim clock stamp `t` in wall time, the others in testbed time), and the
pace the bus really had. Each message is stamped anew with the replaying node's clock (`t` is always testbed time
by the publisher's clock: a live testbed's nodes refuse samples stamped far from their own time); the recorded
stamps stay in the file. Not replayed: the fast-mode clock and
its requests (they would drive the clocks of live nodes), the recorder's own Foxglove views (`foxglove/...`, not
bus traffic) and payloads that were never testbed messages.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from pathlib import Path

import msgspec

from bridge import messages as m
from bridge.node import Node
from sessions.session_file import SessionFile
from sessions.writer import UNDECODABLE

SKIPPED = ("clock", "clock/request")


@dataclass
class Replayed:
    messages: int
    span_s: float  # of recording (arrival) time
    wall_s: float


def replayable(sf: SessionFile) -> set[str]:
    prefix = f"tsat/{sf.rig}/"
    return {t for t, schemas in sf.channels.items()
            if t.startswith(prefix) and schemas != {UNDECODABLE}
            and t[len(prefix):] not in SKIPPED and not t[len(prefix):].startswith("foxglove/")}


def replay(path: str | Path, node: Node, speed: float = 1.0, stop: threading.Event | None = None) -> Replayed:
    """Republish the session at `speed` times its original pace (0: as fast as possible)."""
    sf = SessionFile.open(path)
    src, dst = f"tsat/{sf.rig}/", f"tsat/{node.keys.rig}/"
    stop = stop or threading.Event()
    n, first_ns, last_ns, wall0 = 0, None, 0, time.monotonic()
    for topic, log_ns, data in sf.raw(replayable(sf)):
        try:
            msg = m.decode(data)
        except m.DecodeError:
            continue
        first_ns = log_ns if first_ns is None else first_ns
        last_ns = max(last_ns, log_ns)
        if speed > 0:
            delay = wall0 + (last_ns - first_ns) * 1e-9 / speed - time.monotonic()
            if delay > 0 and stop.wait(delay):
                break
        if stop.is_set():
            break
        node.publish(dst + topic[len(src):], msgspec.structs.replace(msg, source="replay", t=node.now()))
        n += 1
    return Replayed(n, (last_ns - first_ns) * 1e-9 if first_ns is not None else 0.0, time.monotonic() - wall0)
