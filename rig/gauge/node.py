"""The gauge node: polls a TPG controller and publishes each reading as ChamberPressure on `hw/chamber/pressure`.

A failed exchange publishes nothing (a gauge that does not answer has no reading; the router's interlock authority
then finds the pressure stale and closes the interlock: fail safe); it is counted in the heartbeat
(`gauge_timeouts`, `gauge_partial_lines`, `gauge_garbage_bytes`, `gauge_naks`, ...) and reported as an event (at
most one a second per kind). Silence for longer than `SILENT_S` is one critical `gauge_silent` event, its end one
`gauge_back`. A serial port that fails (an adapter unplugged) is reopened every RETRY_S.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Callable

from bridge import messages as m
from bridge.node import Node
from bridge.throttle import EventThrottle
from rig.gauge.tpg import GaugeError, Port, TpgGauge

log = logging.getLogger(__name__)
POLL_S = 0.1  # the controller's own update interval (100 ms)
SILENT_S = 1.0
RETRY_S = 1.0


class GaugeNode:
    def __init__(self, node: Node, gauge: TpgGauge, name: str = "tpg", poll_s: float = POLL_S,
                 reopen: Callable[[], Port] | None = None) -> None:
        self.node, self.gauge, self.name, self.poll_s = node, gauge, name, poll_s
        self._reopen = reopen
        self._events = EventThrottle(node, 1.0)
        self._last_good = time.monotonic()
        self._silent = False

    def poll(self) -> m.ChamberPressure | None:
        """One exchange: the reading published, or the failure counted and reported (None)."""
        try:
            reading = self.gauge.read()
        except GaugeError as exc:
            self._events.event("warning", "gauge_error", f"gauge {self.name}: {exc.kind}: {exc}", per=exc.kind,
                               gauge=self.name, error=exc.kind)
            self._check_silence()
            return None
        except OSError as exc:  # pyserial's SerialException is one
            self.node.count("gauge_port_errors")
            self._events.event("error", "gauge_port_failed", f"gauge {self.name}: serial port failed: {exc}",
                               gauge=self.name)
            self._check_silence()
            self._try_reopen()
            return None
        finally:
            self.node.counters.update(self.gauge.stats.counters())
        msg = m.ChamberPressure(t=self.node.now(), source="hw", gauge=self.name,
                                status=reading.status, pressure_pa=reading.pressure_pa)  # type: ignore[arg-type]
        self.node.publish(self.node.keys.pressure("hw"), msg)
        self._last_good = time.monotonic()
        if self._silent:
            self._silent = False
            self.node.event("info", "gauge_back", f"gauge {self.name} answers again ({reading.status})",
                            gauge=self.name)
        return msg

    def _check_silence(self) -> None:
        if not self._silent and time.monotonic() - self._last_good > SILENT_S:
            self._silent = True
            self.node.event("critical", "gauge_silent", f"gauge {self.name} has given no reading for "
                            f"{SILENT_S:g} s: no chamber pressure, the thrust interlock closes", gauge=self.name)

    def _try_reopen(self) -> None:
        if self._reopen is None:
            return
        time.sleep(RETRY_S)
        try:
            self.gauge.port = self._reopen()
        except OSError as exc:
            log.warning("gauge %s: reopening the port failed: %s", self.name, exc)
            return
        self.node.event("info", "gauge_port_reopened", f"gauge {self.name}: serial port reopened", gauge=self.name)

    def run(self, stop: threading.Event) -> None:
        """Poll every `poll_s` (wall time: a gauge is hardware) until `stop`."""
        next_at = time.monotonic()
        while not stop.is_set():
            self.poll()
            next_at = max(next_at + self.poll_s, time.monotonic())
            stop.wait(max(0.0, next_at - time.monotonic()))
