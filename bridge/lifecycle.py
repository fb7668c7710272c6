"""Process lifetime for node commands: one stop event set by SIGINT/SIGTERM, so every node shuts down the same
clean way (close the recording, undeclare the liveliness token) whether stopped by Ctrl-C or by the supervisor;
and children that die with the process that started them, however it dies."""

from __future__ import annotations

import ctypes
import logging
import os
import signal
import threading
import time
from typing import TYPE_CHECKING, Callable

if TYPE_CHECKING:
    from bridge.node import Node

JOIN_TIMEOUT_S = 5.0
LINK_SETTLE_S = 0.5  # after another node is seen: for its subscriptions to reach this session too
PR_SET_PDEATHSIG = 1  # linux/prctl.h


def stop_on_signals() -> threading.Event:
    """An event set on SIGINT or SIGTERM (call from the main thread)."""
    stop = threading.Event()

    def handler(signum: int, _frame: object) -> None:
        logging.getLogger(__name__).info("signal %s: stopping", signal.Signals(signum).name)
        stop.set()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    return stop


def wait_for_bus(node: Node, timeout_s: float = JOIN_TIMEOUT_S) -> bool:
    """Until another node's liveliness token is visible, then a short settle: a just-started replay publishing flat
    out would otherwise send its first messages before it knows who subscribes. False if nobody turned up."""
    own = node.keys.alive(node.name)
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        replies = node.session.liveliness().get(node.keys.alive(), timeout=1.0)
        if any(r.ok is not None and str(r.ok.key_expr) != own for r in replies):
            time.sleep(LINK_SETTLE_S)
            return True
        time.sleep(0.1)
    return False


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
