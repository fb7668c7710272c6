"""Process lifetime for node commands: one stop event set by SIGINT, SIGTERM or SIGHUP, so every node shuts down the
same clean way (close the recording, undeclare the liveliness token) whether stopped by Ctrl-C or by the supervisor;
children that die with the process that started them, however it dies; and a standard output whose reader may go
away (`hil echo ... | head`) without taking the command, or a testbed's recording, down with it."""

from __future__ import annotations

import ctypes
import errno
import logging
import math
import os
import signal
import sys
import threading
import time
from typing import TYPE_CHECKING, Any, Callable, TextIO

if TYPE_CHECKING:
    from bridge.clock import Clock

PR_SET_PDEATHSIG = 1  # linux/prctl.h


class StopEvent(threading.Event):
    """A node process's stop request, whose `wait` wakes every `POLL_S` even when nothing has set it. Python runs a
    signal handler only in the main thread, and the kernel may hand a SIGTERM to any thread of the process (one of
    Zenoh's): the main thread, blocked in a plain `Event.wait()`, would then sleep through it, and the supervisor
    would SIGKILL a node (a recorder mid-chunk) that was asked to stop cleanly."""

    POLL_S = 0.2

    def wait(self, timeout: float | None = None) -> bool:
        end = math.inf if timeout is None else time.monotonic() + timeout
        while not self.is_set():
            left = end - time.monotonic()
            if left <= 0:
                return False
            super().wait(min(self.POLL_S, left))
        return True


def stop_on_signals() -> StopEvent:
    """An event set on SIGINT, SIGTERM or SIGHUP (call from the main thread). SIGHUP is a terminal or an SSH
    session that went away: by default it kills at once, and a supervisor killed so takes its nodes with it
    (their death signal), the recording cut short mid-chunk; the staged stop, an abort's thrusters off first and
    the recording closed whole last, is the safe answer to an operator who is no longer there."""
    stop = StopEvent()

    def handler(signum: int, _frame: object) -> None:
        logging.getLogger(__name__).info("signal %s: stopping", signal.Signals(signum).name)
        stop.set()

    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, handler)
    return stop


def stop_clock_with(stop: threading.Event, clock: "Clock") -> None:
    """End `clock`'s waits once `stop` is set: a fast-mode participant blocked on a time its master will never give
    (the master stopped first) must still stop."""
    threading.Thread(target=lambda: (stop.wait(), clock.stop()), name="clock-stop", daemon=True).start()


class ClosableStdout:
    """`sys.stdout` for a command whose reader may go away. Python ignores SIGPIPE, so a write to a closed pipe
    raises BrokenPipeError (to a terminal that hung up, EIO) wherever it happens: in a subscription's handler (a
    procedure's progress line) it skipped the rest of the handler, so a `hil run` never saw its verdict and its
    fast testbed stepped on for ever. Here the first such write points file descriptor 1 at /dev/null (what is
    still buffered goes there too, so the interpreter's last flush cannot fail either) and sets `closed`: the
    output ends, the command goes on (`hil run` to its verdict and a complete recording), and a command that
    exists only to print (`hil echo`) watches `closed` to stop."""

    def __init__(self, stream: TextIO) -> None:
        self._stream = stream
        self.closed = threading.Event()

    def _lost(self, exc: OSError) -> None:
        if exc.errno not in (errno.EPIPE, errno.EIO):
            raise exc
        if not self.closed.is_set():
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, self._stream.fileno())
            os.close(devnull)
            self.closed.set()

    def write(self, text: str) -> int:
        try:
            return self._stream.write(text)
        except OSError as exc:
            self._lost(exc)
            return len(text)

    def flush(self) -> None:
        try:
            self._stream.flush()
        except OSError as exc:
            self._lost(exc)
            self._stream.flush()  # now into /dev/null: the buffer empties

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


def closable_stdout() -> ClosableStdout:
    """Put a ClosableStdout in place of `sys.stdout` (once per process; `hil` does it for every command)."""
    if not isinstance(sys.stdout, ClosableStdout):
        sys.stdout = ClosableStdout(sys.stdout)
    return sys.stdout


def setup_logging(verbose: bool = False) -> None:
    logging.basicConfig(level=logging.DEBUG if verbose else logging.INFO,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")


def die_with_parent() -> Callable[[], None]:
    """A `preexec_fn` for subprocess.Popen: the child gets SIGKILL when its parent dies, SIGKILL of the parent
    included (Linux PR_SET_PDEATHSIG), so no orphan keeps a port, a recording or a thruster command alive. Call it
    in the parent: it notes the parent's pid, and a child whose parent died before the prctl took hold exits."""
    parent = os.getpid()

    def preexec() -> None:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        if os.getppid() != parent:
            os._exit(1)

    return preexec
