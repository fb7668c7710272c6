"""CAN logs of the raw link, written and read by python-can, so the lab's CAN tools and the testbed share files.

Format: candump's `.log` (`(1700000000.100000) can0 100#0000D43000001900 R`), because it is what the EM's bench
captures (`candump -l`), plain text (grep, diff, a test log written by hand), and python-can reads and writes it
with microsecond stamps, CAN FD and the direction (R received from the EM, T sent to it). Any other suffix
python-can's `can.Logger` / `can.LogReader` know (`.blf` for Vector tools, `.asc`, `.trc`, ...) works too.
"""

from __future__ import annotations

import io
import math
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import can

from fsw_link.stats import LinkStats

CANDUMP_SUFFIX = ".log"
SESSION_SUFFIX = ".can.log"  # beside session-X.mcap: session-X.can.log
DEFAULT_CHANNEL = "can0"  # a candump interface name; the link has one bus


class CanLogError(ValueError):
    """A CAN log that cannot be written, with the reason."""


def session_log_path(session: str | Path) -> Path:
    """Where the raw link of a session recording goes: beside it, `<session>.can.log`."""
    session = Path(session)
    return session.with_name(session.stem + SESSION_SUFFIX)


def unused_path(path: Path) -> Path:
    """`path`, or the first `<stem>.segN<suffixes>` beside it that does not exist yet (N from 2): a restarted link
    continues its log in a new file, as the recorder continues a session in a new segment; none is truncated."""
    if not path.exists():
        return path
    name = path.name
    stem, dot, suffixes = name.partition(".")
    n = 2
    while (candidate := path.with_name(f"{stem}.seg{n}{dot}{suffixes}")).exists():
        n += 1
    return candidate


def copy_frame(frame: can.Message, check: bool = False, **changes) -> can.Message:
    """A copy of `frame` with `changes`; `check` makes python-can validate it (ValueError if inconsistent)."""
    fields = dict(timestamp=frame.timestamp, arbitration_id=frame.arbitration_id, is_extended_id=frame.is_extended_id,
                  is_remote_frame=frame.is_remote_frame, is_error_frame=frame.is_error_frame, channel=frame.channel,
                  dlc=frame.dlc, data=frame.data, is_fd=frame.is_fd, is_rx=frame.is_rx,
                  bitrate_switch=frame.bitrate_switch, error_state_indicator=frame.error_state_indicator)
    fields.update(changes)
    return can.Message(**fields, check=check)


class CanLog:
    """Every frame of the link, both directions, into one log file (python-can picks the format by suffix).

    Thread-safe: the link receives on one thread and sends from the bus's callback threads.
    """

    def __init__(self, path: str | Path, channel: str = DEFAULT_CHANNEL):
        self.path = unused_path(Path(path))
        self.channel = channel
        self.frames = 0
        try:
            self._writer = can.Logger(str(self.path))
        except (OSError, ValueError) as exc:
            raise CanLogError(f"CAN log {self.path}: {exc}") from exc
        self._lock = threading.Lock()
        self._closed = False

    def write(self, frame: can.Message, received: bool) -> None:
        """One frame: received from the EM (its own time stamp kept) or sent to it (stamped now)."""
        entry = copy_frame(frame, timestamp=frame.timestamp if received else time.time(), is_rx=received,
                           channel=self.channel)
        with self._lock:
            if self._closed:  # a frame racing the session's end belongs to no session
                return
            self._writer.on_message_received(entry)
            self.frames += 1

    def flush(self) -> None:
        """Push buffered lines to the file, so a crash loses at most what came since the last flush."""
        with self._lock:
            file = getattr(self._writer, "file", None)
            if not self._closed and file is not None:
                file.flush()

    def close(self) -> None:
        with self._lock:
            if not self._closed:
                self._closed = True
                self._writer.stop()


def read_log(path: Path, stats: LinkStats, on_bad: Callable[[int, str], None]) -> Iterator[can.Message]:
    """The frames of a CAN log in file order; every line that is no frame is counted and passed to `on_bad`.

    candump `.log` is read line by line (each through python-can's own reader), so one bad line costs only itself;
    other formats are streamed by `can.LogReader`, and a file that breaks off ends the replay there, counted once.
    """
    if path.suffix.lower() == CANDUMP_SUFFIX:
        with path.open(encoding="utf-8", errors="replace") as file:
            for number, line in enumerate(file, 1):
                if not line.strip():
                    continue
                try:
                    frames = [_checked(f) for f in can.CanutilsLogReader(io.StringIO(line))]
                except (ValueError, IndexError) as exc:
                    stats.bad_log_lines += 1
                    on_bad(number, f"not a candump frame `(TIME) IFACE ID#DATA` ({exc or type(exc).__name__}): "
                                   f"{line.strip()[:80]!r}")
                    continue
                yield from frames
        return
    try:
        for frame in can.LogReader(str(path)):
            yield _checked(frame)
    except Exception as exc:  # noqa: BLE001 - python-can's readers raise whatever their parsers do on a damaged file
        stats.bad_log_lines += 1
        on_bad(0, f"the rest of the file is unreadable: {exc}")


def _checked(frame: can.Message) -> can.Message:
    """python-can's readers trust the file: check the frame as python-can would a new one, and its time stamp."""
    if not math.isfinite(frame.timestamp):
        raise ValueError(f"time stamp {frame.timestamp} is not a number")
    if frame.is_error_frame:
        return frame
    return copy_frame(frame, check=True)
