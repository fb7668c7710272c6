"""The status board: node health and counters, link statistics, the sensor-source map, the procedure and its
verdicts, and the event log, rendered as HTML fragments for the page. Not Markdown: viser's Markdown component
re-parses its whole text on every update, which cost each page about a tenth of a core at the status board's rate;
an HTML fragment is set as it is.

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
ALARM = '<b style="color:#c92a2a">{}</b>'
SEVERITY_MARK = {"debug": "debug", "info": "info", "warning": "<b>WARN</b>", "error": ALARM.format("ERROR"),
                 "critical": ALARM.format("CRITICAL")}
BLOCK = '<div style="padding:0 12px 10px;font-size:13px;line-height:1.45">{}</div>'
TABLE = '<table style="border-collapse:collapse;width:100%;font-size:12px">{}</table>'
CELL = '<td style="padding:1px 4px;border-bottom:1px solid #e9ecef;vertical-align:top;overflow-wrap:anywhere">{}</td>'
HEAD = '<th style="padding:1px 4px;text-align:left;border-bottom:1px solid #adb5bd">{}</th>'
WALL_CLOCK_AFTER = 1e8  # a testbed time this large is Unix time (real-time mode); smaller ones are fast-mode seconds


def esc(text: object) -> str:
    """Bus text made inert in HTML: node names and event texts come from any process on the bus."""
    return html.escape(str(text)).replace("\n", " ")


def block(inner: str) -> str:
    """One status section as the page shows it."""
    return BLOCK.format(inner)


def _row(cells: list[str], cell: str = CELL) -> str:
    return "<tr>" + "".join(cell.format(c) for c in cells) + "</tr>"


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
        # Bumped when the procedure, the sources or the events change, so the page shows those at once; heartbeats
        # (ten or more a second) do not bump it: the node table is re-rendered on a steady cadence instead.
        self.version = 0

    def on_health(self, msg: m.NodeHealth, _key: str = "") -> None:
        with self._lock:
            self.health[msg.node] = (msg, self._clock())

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

    def nodes_html(self) -> str:
        now = self._clock()
        rows = [_row(["node", "state", "uptime s", "in", "out", "errors, overruns", "other"], HEAD)]
        links: list[str] = []
        with self._lock:
            for name, (h, seen) in sorted(self.health.items()):
                age = now - seen
                state = "ok" if age < STALE_S else ALARM.format(f"SILENT {age:.0f} s")
                c = h.counters
                errors = sum(c.get(k, 0) for k in ERROR_COUNTERS)
                other = ", ".join(f"{k} {_fmt(v)}" for k, v in sorted(c.items())
                                  if v and k not in ("msgs_in", "msgs_out", *ERROR_COUNTERS)
                                  and not k.startswith("link_"))
                rows.append(_row([esc(name), state, f"{h.uptime_s:.0f}", _fmt(c.get("msgs_in", 0)),
                                  _fmt(c.get("msgs_out", 0)), f"<b>{_fmt(errors)}</b>" if errors else "0", esc(other)]))
                links += [f"{esc(name)}.{esc(k[5:])} {_fmt(v)}" for k, v in sorted(c.items()) if k.startswith("link_")]
        if len(rows) == 1:
            rows.append(_row(["(no heartbeat yet)"] + [""] * 6))
        link = ", ".join(links) if links else "no link node on the bus"
        return block("<b>Nodes</b>" + TABLE.format("".join(rows)) + f"<b>Link:</b> {link}")

    def procedure_html(self) -> str:
        with self._lock:
            p = self.procedure
            verdicts = list(self.verdicts)
        if p is None:
            head = "<b>Procedure:</b> none"
        else:
            head = (f"<b>Procedure:</b> {esc(p.procedure)} · step <b>{esc(p.step)}</b> · {esc(p.state)}"
                    + (f" · verdict <b>{esc(p.verdict)}</b>" if p.verdict else "")
                    + (f"<br>{esc(p.detail)}" if p.detail else ""))
        if verdicts:
            head += "<br><b>Verdicts:</b> " + "; ".join(f"{esc(v.procedure)}/{esc(v.step)}: {esc(v.verdict)}"
                                                     for v in verdicts)
        return block(head)

    def events_html(self) -> str:
        with self._lock:
            events = list(self.events)
        if not events:
            return block("<b>Events:</b> none yet")
        lines = [f"{SEVERITY_MARK.get(e.severity, '')} <code>{testbed_time(e.t)}</code> <b>{esc(e.node)}</b> "
                 f"{esc(e.kind)}: {esc(e.text)}" for e in events]
        return block("<b>Events</b> (newest first)<br>" + "<br>".join(lines))

    def sources_html(self) -> str:
        """The sensor-source map: each channel's mode and the source in use (switches on the Controls tab)."""
        with self._lock:
            sources = sorted(self.sources.values(), key=lambda s: s.channel)
        if not sources:
            return block("<b>Sources:</b> no routing map on the bus")
        cells = [f"{esc(s.channel)} {esc(s.mode)}→<b>{esc(s.selected)}</b>" for s in sources]
        return block("<b>Sources</b> (mode→in use): " + " · ".join(cells))

    def snapshot(self) -> tuple[dict[str, tuple[m.NodeHealth, float]], list[m.SourceSelection]]:
        """The latest heartbeats (with when each arrived, on this board's clock) and the source map, by channel."""
        with self._lock:
            return dict(self.health), sorted(self.sources.values(), key=lambda s: s.channel)

    def source_of(self, channel: str) -> m.SourceSelection | None:
        with self._lock:
            return self.sources.get(channel)
