"""Offset and drift of the EM's clock against testbed time, estimated from telemetry arrival times."""

from __future__ import annotations

import math


class ClockSync:
    """Exponentially weighted least-squares line through (fsw_time, t_arrival - fsw_time).

    Why a fitted line and not the last difference: the difference jitters with transport latency, and
    the slope of the line is the drift the operator wants to see. The weight decays per sample with
    time constant `memory` samples, so a changed drift shows within that many records. A FSW clock that
    jumps back (EM reboot) restarts the estimate and is counted in `resets`.
    """

    def __init__(self, memory: float = 200.0):
        self._decay = math.exp(-1.0 / memory)
        self.resets = 0
        self._clear()

    def _clear(self) -> None:
        self._x0: float | None = None
        self._last_x = 0.0
        self._sw = self._sx = self._sy = self._sxx = self._sxy = 0.0
        self.samples = 0

    def update(self, fsw_time: float, t_arrival: float) -> None:
        if self._x0 is not None and fsw_time < self._last_x:
            self.resets += 1
            self._clear()
        if self._x0 is None:
            self._x0 = fsw_time
        x, y, k = fsw_time - self._x0, t_arrival - fsw_time, self._decay
        self._sw = k * self._sw + 1.0
        self._sx = k * self._sx + x
        self._sy = k * self._sy + y
        self._sxx = k * self._sxx + x * x
        self._sxy = k * self._sxy + x * y
        self._last_x = fsw_time
        self.samples += 1

    @property
    def drift(self) -> float:
        """EM clock rate error, testbed seconds per EM second minus 1 (positive: the EM clock is slow)."""
        denominator = self._sw * self._sxx - self._sx * self._sx
        if self.samples < 2 or denominator <= 1e-12 * max(1.0, self._sw * self._sxx):
            return 0.0
        return (self._sw * self._sxy - self._sx * self._sy) / denominator

    @property
    def offset(self) -> float:
        """Testbed time minus EM time at the latest sample, latency included (s); NaN before any sample."""
        if self._x0 is None:
            return math.nan
        mean_x, mean_y = self._sx / self._sw, self._sy / self._sw
        return mean_y + self.drift * (self._last_x - self._x0 - mean_x)

    def to_testbed(self, fsw_time: float) -> float:
        """Testbed time of an EM time stamp, by the current estimate."""
        return fsw_time + self.offset + self.drift * (fsw_time - self._last_x)
