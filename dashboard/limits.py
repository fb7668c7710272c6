"""The limits panel: the current state of every watched telemetry entry (from the session manager's `limit` events,
sessions/limits.py) in its colour, and the PPU's channels as their telemetry last read (actuator/ppu: HV,
polarity, V, I, eq. 2.2 thrust). Thread-safe; fed by bus callbacks, rendered as one HTML fragment."""

from __future__ import annotations

import threading

from bridge import messages as m
from dashboard.glance import AMBER, GREEN, RED
from dashboard.status import HEAD, TABLE, _row, block, esc, testbed_time

COLOUR = {"normal": GREEN, "yellow": AMBER, "red": RED}


class LimitBoard:
    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.states: dict[tuple[str, str, str], m.SessionEvent] = {}  # (limit, key, field) -> its latest event
        self.ppu: m.PpuTelemetry | None = None
        self.version = 0  # bumped on a change of limit state (the PPU line follows the status cadence)

    def on_event(self, msg: m.SessionEvent, _key: str = "") -> None:
        if msg.kind != "limit":
            return
        d = msg.data
        with self._lock:
            self.states[(str(d.get("name", "?")), str(d.get("key", "?")), str(d.get("field", "?")))] = msg
            self.version += 1

    def on_ppu(self, msg: m.PpuTelemetry, _key: str = "") -> None:
        self.ppu = msg

    def html(self) -> str:
        with self._lock:
            states = sorted(self.states.items())
        ppu = self.ppu
        if states:
            rows = [_row(["limit", "field", "state", "value", "limit value", "since"], HEAD)]
            for (name, key, field), e in states:
                level = str(e.data.get("level", "?"))
                limit = e.data.get("limit")
                rows.append(_row([esc(name), f"{esc(key)} {esc(field)}",
                                  f'<b style="color:{COLOUR.get(level, "#000")}">{esc(level.upper())}</b>',
                                  f"{e.data.get('value', float('nan')):.4g}",
                                  "" if limit is None else f"{limit:.4g}", testbed_time(e.t)]))
            limits = "<b>Limits</b>" + TABLE.format("".join(rows))
        else:
            limits = "<b>Limits:</b> every watched value within limits (no crossing yet)"
        if ppu is None:
            return block(limits + "<br><b>PPU:</b> no telemetry")
        channels = " · ".join(
            f"{i}: {'HV' if hv else 'off'} {'+' if p > 0 else '-' if p < 0 else '0'} {v:.0f} V {a * 1e6:.0f} uA "
            f"{f * 1e6:.1f} uN" for i, (hv, p, v, a, f) in enumerate(zip(
                ppu.hv_enabled, ppu.polarity, ppu.voltage_v, ppu.current_a, ppu.thrust_est_n)))
        return block(limits + f"<br><b>PPU</b> ({esc(ppu.source)}): {channels}")
