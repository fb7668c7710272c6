"""The first glance: the tab the page opens on, with what a test engineer asks first, each row green or red.

1. the procedure, its step and state, and its verdict;
2. the attitude- and rate-determination errors now, against the tolerances of the procedure that runs (its
   `att_tol_deg` / `rate_tol_deg_s` parameters; `[glance]` in dashboard.toml when none runs or it has none);
3. the chamber and its interlocks, only while a message arrives under `tsat/<rig>/chamber/**`: the thrust
   interlock (PERMITS in green, CLOSED in red with its reason, OVERRIDDEN in amber with who; a verdict older than
   INTERLOCK_STALE_S of testbed time reads as closed, as every gate then is), the chamber pressure with its source
   and the gauge's status, and any other chamber message by its fields (a false or "open"/"tripped"/"fault" field
   whose name says interlock turns the row red);
4. every node that is not healthy: silent (no heartbeat for `STALE_S`) or counting errors or overruns in the
   last `RECENT_S` of wall time (a count that stopped growing is history, on the Status tab);
5. every channel meant for hardware (mode `hw` or `auto`) that runs on simulation now, with the router's reason.

Everything else (the whole node table, sources, events, camera, controls) is one click away on the other tabs.
Rendered as one HTML fragment, like the status board (status.py), at the same cadence.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from typing import Any

import msgspec

from bridge import messages as m
from bridge.interlock import InterlockConfig
from dashboard.status import ERROR_COUNTERS, STALE_S, Status, esc

RECENT_S = 10.0
GREEN, RED, AMBER, GREY = "#2b8a3e", "#c92a2a", "#e67700", "#868e96"
ROW = ('<div data-glance="{key}" style="display:flex;gap:10px;align-items:baseline;padding:6px 12px;'
       'border-left:6px solid {color};margin:0 0 6px;background:#f8f9fa">'
       '<div style="min-width:92px;font-size:12px;color:#495057;text-transform:uppercase">{label}</div>'
       '<div style="font-size:15px;line-height:1.35;overflow-wrap:anywhere">{body}</div></div>')
STATE_COLOR = {"running": "#1971c2", "passed": GREEN, "failed": RED, "aborted": RED, "error": RED}
VERDICT_COLOR = {"pass": GREEN}
BAD_WORDS = ("open", "tripped", "fault", "unsafe", "fail")
INTERLOCK_STALE_S = InterlockConfig.fresh_s  # a gate holding a verdict this old is closed


def _row(key: str, label: str, body: str, color: str) -> str:
    return ROW.format(key=key, label=label, body=body, color=color)


def _b(text: str, color: str) -> str:
    return f'<b style="color:{color}">{text}</b>'


class Glance:
    """What the glance needs beyond the status board: error history per node, the chamber's latest message."""

    def __init__(self, status: Status, att_tol_deg: float, rate_tol_deg_s: float, clock=time.monotonic) -> None:
        self.status = status
        self.att_tol_deg, self.rate_tol_deg_s = att_tol_deg, rate_tol_deg_s
        self._clock = clock
        self._lock = threading.Lock()
        self._errors: dict[str, deque[tuple[float, float]]] = {}  # node -> (when, its error counters' sum)
        self.chamber: dict[str, m.Msg] = {}  # the latest chamber message of each type

    def on_health(self, msg: m.NodeHealth, _key: str = "") -> None:
        total = sum(msg.counters.get(k, 0.0) for k in ERROR_COUNTERS)
        now = self._clock()
        with self._lock:
            hist = self._errors.setdefault(msg.node, deque())
            hist.append((now, total))
            while len(hist) > 1 and hist[1][0] <= now - RECENT_S:
                hist.popleft()

    def on_chamber(self, msg: m.Msg, _key: str = "") -> None:
        with self._lock:
            self.chamber[type(msg).__name__] = msg

    def recent_errors(self, node: str) -> float:
        """How many errors and overruns `node` counted in about the last RECENT_S."""
        with self._lock:
            hist = self._errors.get(node)
            return max(0.0, hist[-1][1] - hist[0][1]) if hist else 0.0  # (a restarted node counts from 0)

    # --- rows -----------------------------------------------------------------------------------------------------

    def procedure_row(self) -> str:
        p = self.status.procedure
        if p is None:
            return _row("procedure", "Procedure", "none running", GREY)
        verdict = p.verdict or ""
        color = VERDICT_COLOR.get(verdict, RED) if verdict else STATE_COLOR.get(p.state, GREY)
        body = (f"<b>{esc(p.procedure)}</b> · step <b>{esc(p.step)}</b> · {_b(esc(p.state), STATE_COLOR.get(p.state, GREY))}"
                + (f" · verdict {_b(esc(verdict), color)}" if verdict else ""))
        return _row("procedure", "Procedure", body, color)

    def tolerances(self) -> tuple[float, float, str]:
        """(attitude deg, rate deg/s, where from): the running procedure's own, else the configured ones."""
        p = self.status.procedure
        params = p.params if p is not None and p.state == "running" else {}
        att, rate = params.get("att_tol_deg"), params.get("rate_tol_deg_s")
        att = float(att) if _finite(att) else self.att_tol_deg
        rate = float(rate) if _finite(rate) else self.rate_tol_deg_s
        return att, rate, (f"tolerances of {esc(p.procedure)}" if params and p is not None else "default tolerances")

    def errors_row(self, latest: tuple[float, Any] | None, t_now: float, truth_since: float | None) -> str:
        """`latest` is the estimate trace's last row (t, (angle, rate, AD error, rate error, trace P));
        `truth_since` the time of the first truth the dashboard has (an estimate before it has no error)."""
        att_tol, rate_tol, origin = self.tolerances()
        if latest is None or truth_since is None or latest[0] < truth_since:
            what = "no estimate yet" if latest is None else "no truth to compare the estimate with"
            return _row("errors", "Errors now", f"{what} · tolerances ±{att_tol:g}° / ±{rate_tol:g}°/s", GREY)
        t, row = latest
        att, rate = float(row[2]), float(row[3])
        att_ok, rate_ok = abs(att) <= att_tol, abs(rate) <= rate_tol
        age = t_now - t
        stale = f" · {_b(f'estimate silent {age:.0f} s', RED)}" if age > STALE_S else ""
        limit = f'<span style="color:{GREY};font-size:13px">'
        body = (f"attitude {_b(f'{att:+.2f}°', GREEN if att_ok else RED)} {limit}within ±{att_tol:g}°</span><br>"
                f"rate {_b(f'{rate:+.3f}°/s', GREEN if rate_ok else RED)} {limit}within ±{rate_tol:g}°/s</span>"
                f"{stale}<br>{limit}({origin})</span>")
        return _row("errors", "Errors now", body, GREEN if att_ok and rate_ok and not stale else RED)

    def chamber_row(self, t_now: float = math.nan) -> str:
        """Only while a chamber message exists: the interlock first, then the pressure, then anything else."""
        with self._lock:
            msgs = dict(self.chamber)
        if not msgs:
            return ""
        color, cells = GREEN, []
        lock = msgs.pop("Interlock", None)
        if isinstance(lock, m.Interlock):
            age = t_now - lock.t
            if age > INTERLOCK_STALE_S:
                color, word = RED, f"CLOSED (no verdict for {age:.0f} s)"
            elif not lock.permit:
                color, word = RED, "CLOSED"
            elif lock.override:
                color, word = AMBER, f"OVERRIDDEN by {esc(lock.override_by)}"
            else:
                word = "PERMITS"
            cells.append(f"interlock {_b(word, color)}: {esc(lock.reason)}")
        pressure = msgs.pop("ChamberPressure", None)
        if isinstance(pressure, m.ChamberPressure):
            value = f"{pressure.pressure_pa:.3g} Pa" if pressure.pressure_pa is not None else "no reading"
            cells.append(f"pressure <b>{value}</b> ({esc(pressure.source)}, {esc(pressure.gauge)} "
                         f"{esc(pressure.status)})")
        for msg in msgs.values():
            for name, value in msgspec.structs.asdict(msg).items():
                if name in ("t", "source"):
                    continue
                alarm = "interlock" in name and (value is False or str(value).lower() in BAD_WORDS)
                color = RED if alarm else color
                text = f"{esc(name)} {esc(value)}"
                cells.append(_b(text, RED) if alarm else text)
        return _row("chamber", "Chamber", " · ".join(cells), color)

    def nodes_row(self) -> str:
        now = self._clock()
        health, _ = self.status.snapshot()
        if not health:
            return _row("nodes", "Nodes", "no heartbeat yet", GREY)
        silent = [f"{_b(esc(n), RED)} silent {now - seen:.0f} s" for n, (_h, seen) in sorted(health.items())
                  if now - seen >= STALE_S]
        erring = [f"{_b(esc(n), AMBER)} {self.recent_errors(n):.0f} errors/overruns in {RECENT_S:g} s"
                  for n, (_h, seen) in sorted(health.items()) if now - seen < STALE_S and self.recent_errors(n) > 0]
        if not silent and not erring:
            return _row("nodes", "Nodes", f"all {len(health)} healthy", GREEN)
        return _row("nodes", "Nodes", " · ".join(silent + erring), RED if silent else AMBER)

    def sources_row(self) -> str:
        _, sources = self.status.snapshot()
        if not sources:
            return _row("sources", "Sources", "no routing map on the bus", GREY)
        meant = [s for s in sources if s.mode != "sim"]
        off = [s for s in meant if s.selected == "sim"]
        if not off:
            return _row("sources", "Sources", f"all {len(meant)} hardware channels on hardware", GREEN)
        cells = [f"{_b(esc(s.channel), RED)} {esc(s.mode)}→sim" + (f" ({esc(s.reason)})" if s.reason else "")
                 for s in off]
        return _row("sources", "On simulation", f"{len(off)} of {len(meant)} hardware channels: " + " · ".join(cells),
                    RED)

    def html(self, latest_estimate: tuple[float, Any] | None, t_now: float, truth_since: float | None) -> str:
        rows = (self.procedure_row(), self.errors_row(latest_estimate, t_now, truth_since), self.chamber_row(t_now),
                self.nodes_row(), self.sources_row())
        return '<div style="padding:4px 8px 8px">' + "".join(rows) + "</div>"


def _finite(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
