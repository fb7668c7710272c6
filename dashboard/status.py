"""The status board: node health and counters, link statistics, the sensor-source map, the procedure and its
verdicts, and the event log, rendered as Markdown for the page.

A node counts as stale when its heartbeat is older than `STALE_S` of wall time (heartbeats come every second), so
a killed node turns red on the page within a few seconds even though nothing tells the dashboard it died.
"""

from __future__ import annotations

import html
import threading
import time
from collections import deque

from bridge import messages as m

STALE_S = 3.5
ERROR_COUNTERS = ("decode_errors", "callback_errors", "loop_overruns")
SEVERITY_MARK = {"debug": "debug", "info": "info", "warning": "**WARN**", "error": "**ERROR**",
                 "critical": "**CRITICAL**"}
WALL_CLOCK_AFTER = 1e8  # a testbed time this large is Unix time (real-time mode); smaller ones are fast-mode seconds


def esc(text: object) -> str:
    """Bus text made inert in Markdown tables: node names and event texts come from any process on the bus."""
    return html.escape(str(text)).replace("|", "\\|").replace("`", "'").replace("\n", " ")


def testbed_time(t: float) -> str:
    """Wall-clock time of day (UTC) in real-time mode, seconds in fast mode."""
    if t > WALL_CLOCK_AFTER:
        return time.strftime("%H:%M:%S", time.gmtime(t)) + f".{int(t * 10) % 10}"
    return f"{t:.1f} s"


def _fmt(v: float) -> str:
    return f"{v:.0f}" if float(v).is_integer() else f"{v:.3g}"


class Status:
    """Latest health, sources, procedure and events (thread-safe; fed by bus callbacks)."""

    def __init__(self, event_lines: int, clock=time.monotonic) -> None:
        self._lock = threading.Lock()
        self._clock = clock
        self.health: dict[str, tuple[m.NodeHealth, float]] = {}
        self.sources: dict[str, m.SourceSelection] = {}
        self.procedure: m.ProcedureStatus | None = None
        self.verdicts: deque[m.ProcedureStatus] = deque(maxlen=10)
        self.events: deque[m.SessionEvent] = deque(maxlen=event_lines)
        self.version = 0  # bumped on every change, so the page is re-rendered only when something changed

    def on_health(self, msg: m.NodeHealth, _key: str = "") -> None:
        with self._lock:
            self.health[msg.node] = (msg, self._clock())
            self.version += 1

    def on_source(self, msg: m.SourceSelection, key: str = "") -> None:
        if "/routing/set/" in key:
            return  # an operator's request, not the router's map
        with self._lock:
            self.sources[msg.channel] = msg
            self.version += 1

    def on_procedure(self, msg: m.ProcedureStatus, _key: str = "") -> None:
        with self._lock:
            self.procedure = msg
            if msg.verdict is not None:
                self.verdicts.appendleft(msg)
            self.version += 1

    def on_event(self, msg: m.SessionEvent, _key: str = "") -> None:
        with self._lock:
            self.events.appendleft(msg)
            self.version += 1

    # --- rendering ------------------------------------------------------------------------------------------------

    def nodes_markdown(self) -> str:
        now = self._clock()
        rows = ["| node | state | uptime s | in | out | errors, overruns | other |", "|---|---|---|---|---|---|---|"]
        links: list[str] = []
        with self._lock:
            for name, (h, seen) in sorted(self.health.items()):
                age = now - seen
                state = "ok" if age < STALE_S else f"**SILENT {age:.0f} s**"
                c = h.counters
                errors = sum(c.get(k, 0) for k in ERROR_COUNTERS)
                other = ", ".join(f"{k} {_fmt(v)}" for k, v in sorted(c.items())
                                  if v and k not in ("msgs_in", "msgs_out", *ERROR_COUNTERS)
                                  and not k.startswith("link_"))
                rows.append(f"| {esc(name)} | {state} | {h.uptime_s:.0f} | {_fmt(c.get('msgs_in', 0))} | "
                            f"{_fmt(c.get('msgs_out', 0))} | {'**' + _fmt(errors) + '**' if errors else '0'} | "
                            f"{esc(other)} |")
                links += [f"{esc(name)}.{esc(k[5:])} {_fmt(v)}" for k, v in sorted(c.items()) if k.startswith("link_")]
        if len(rows) == 2:
            rows.append("| (no heartbeat yet) | | | | | | |")
        link = ", ".join(links) if links else "no link node on the bus"
        return "**Nodes**\n\n" + "\n".join(rows) + f"\n\n**Link:** {link}"

    def procedure_markdown(self) -> str:
        with self._lock:
            p = self.procedure
            verdicts = list(self.verdicts)
        if p is None:
            head = "**Procedure:** none"
        else:
            head = (f"**Procedure:** {esc(p.procedure)} · step **{esc(p.step)}** · {esc(p.state)}"
                    + (f" · verdict **{esc(p.verdict)}**" if p.verdict else "")
                    + (f"\n\n{esc(p.detail)}" if p.detail else ""))
        if verdicts:
            head += "\n\n**Verdicts:** " + "; ".join(f"{esc(v.procedure)}/{esc(v.step)}: {esc(v.verdict)}"
                                                    for v in verdicts)
        return head

    def events_markdown(self) -> str:
        with self._lock:
            events = list(self.events)
        if not events:
            return "**Events:** none yet"
        lines = [f"{SEVERITY_MARK.get(e.severity, '')} `{testbed_time(e.t)}` **{esc(e.node)}** {esc(e.kind)}: "
                 f"{esc(e.text)}" for e in events]
        return "**Events** (newest first)\n\n" + "  \n".join(lines)

    def sources_markdown(self) -> str:
        """The sensor-source map: each channel's mode and the source in use (switches on the Controls tab)."""
        with self._lock:
            sources = sorted(self.sources.values(), key=lambda s: s.channel)
        if not sources:
            return "**Sources:** no routing map on the bus"
        cells = [f"{esc(s.channel)} {s.mode}→**{s.selected}**" for s in sources]
        return "**Sources** (mode→in use): " + " · ".join(cells)

    def source_of(self, channel: str) -> m.SourceSelection | None:
        with self._lock:
            return self.sources.get(channel)
