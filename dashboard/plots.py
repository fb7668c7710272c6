"""The live plots: what each shows, and the window of data it is given.

x is seconds before the latest testbed time on the bus (so a fast-mode run scrolls like a real-time one). Each
window is computed once per refresh and shared by every page showing that window.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from bridge.em_model import N_FACES
from bridge.interlock import InterlockConfig
from dashboard.telemetry import Telemetry, Trace

STALE_S = 5.0
LIMIT_UNKNOWN_PA = InterlockConfig.limit_pa  # drawn until an interlock verdict says the configured limit
FACE_COLOURS = ("#d62728", "#2ca02c", "#1f77b4", "#ff7f0e", "#9467bd", "#17becf")
Columns = list[np.ndarray]


def _col(trace: Trace | None, column: int, grid: np.ndarray) -> np.ndarray:
    rows = trace.at(grid) if trace is not None else None
    return np.zeros(len(grid)) if rows is None else rows[:, column]


def _series(label: str, colour: str, dashed: bool = False) -> dict:
    """A uPlot series: commanded values dashed, measured ones solid."""
    return {"label": label, "stroke": colour, "width": 1.5, "points": {"show": False},
            **({"dash": [6, 4]} if dashed else {})}


@dataclass(frozen=True)
class PlotSpec:
    title: str
    series: tuple[dict, ...]
    columns: Callable[[Telemetry, np.ndarray], Columns]
    feed: Callable[[Telemetry], list[Trace | None]]  # the traces behind it, to say when they have gone quiet
    log_y: bool = False  # a logarithmic y axis (the chamber pressure spans ten decades from vent to vacuum)

    def since(self, tm: Telemetry) -> float | None:
        """Testbed time of the first sample of any of its traces (None: no data yet)."""
        firsts = [t for tr in self.feed(tm) if tr is not None and (t := tr.first_t()) is not None]
        return min(firsts) if firsts else None

    def heading(self, tm: Telemetry) -> str:
        """The title, saying so when none of its traces has data in the last STALE_S of testbed time
        (the plot then holds the last value, or zero, which must not be read as a measurement)."""
        latest = [tr.latest()[0] for tr in self.feed(tm) if tr is not None and len(tr)]
        if not latest:
            return f"{self.title} · no data"
        age = tm.t_latest - max(latest)
        return f"{self.title} · silent {age:.0f} s" if age > STALE_S else self.title


def plot_specs(n_thrusters: int) -> tuple[PlotSpec, ...]:
    """Every plot of the page; the thruster plot has a commanded and an actual series per configured thruster."""

    def thrusters(tm: Telemetry, g: np.ndarray) -> Columns:
        n = tm.n_thrusters
        out = []
        for kind in (0, 1):  # commanded, actual
            out += [_col(tm.thrusters, kind * n + i, g) if i < n else np.zeros(len(g)) for i in range(n_thrusters)]
        return out

    colour = [FACE_COLOURS[i % len(FACE_COLOURS)] for i in range(n_thrusters)]

    def chamber(tm: Telemetry, g: np.ndarray) -> Columns:
        """Pressure and the interlock's limit; before any reading both hold the limit (a log axis has no 0)."""
        limit = np.full(len(g), tm.limit_pa or LIMIT_UNKNOWN_PA)
        rows = tm.pressure.at(g)
        return [limit if rows is None else rows[:, 0], limit]

    def estimate(tm: Telemetry) -> list[Trace | None]:
        return [tm.estimate]

    faces = tuple(_series(f"face {f}", FACE_COLOURS[f]) for f in range(N_FACES))
    return (
        PlotSpec("Attitude-determination error (deg)", (_series("AD error", "#d62728"),),
                 lambda tm, g: [_col(tm.estimate, 2, g)], estimate),
        PlotSpec("Rate-determination error (deg/s)", (_series("rate error", "#9467bd"),),
                 lambda tm, g: [_col(tm.estimate, 3, g)], estimate),
        PlotSpec("Angle about Z (deg)", (_series("truth", "#222222"), _series("estimate", "#1f77b4"),
                                         _series("commanded", "#2ca02c", dashed=True)),
                 lambda tm, g: [_col(tm.truth, 0, g), _col(tm.estimate, 0, g), _col(tm.command, 0, g)],
                 lambda tm: [tm.truth, tm.estimate, tm.command]),
        PlotSpec("Sun sensors (mV)", faces, lambda tm, g: [_col(tm.sun[f], 0, g) for f in range(N_FACES)],
                 lambda tm: list(tm.sun)),
        PlotSpec("Gyro rates (deg/s)", faces, lambda tm, g: [_col(tm.gyro[f], 0, g) for f in range(N_FACES)],
                 lambda tm: list(tm.gyro)),
        PlotSpec("Thrusters (fraction of full)",
                 tuple(_series(f"cmd {i}", colour[i], dashed=True) for i in range(n_thrusters))
                 + tuple(_series(f"actual {i}", colour[i]) for i in range(n_thrusters)), thrusters,
                 lambda tm: [tm.thrusters]),
        PlotSpec("Filter covariance trace", (_series("trace P", "#8c564b"),),
                 lambda tm, g: [_col(tm.estimate, 4, g)], estimate),
        PlotSpec("Chamber pressure (Pa, log)", (_series("pressure", "#222222"),
                                                _series("interlock limit", "#c92a2a", dashed=True)),
                 chamber, lambda tm: [tm.pressure], log_y=True),
    )


def window_data(tm: Telemetry, specs: tuple[PlotSpec, ...], span_s: float, points: int
                ) -> list[tuple[np.ndarray, ...]] | None:
    """For each plot, (x, y...) over the last `span_s`, from its first sample on (call with tm.lock held); None
    before any data. Within one plot a series that starts later than the others holds its first value back to
    the plot's start (uPlot wants one x for all series, and viser's arrays cannot carry gaps)."""
    if not math.isfinite(tm.t_latest):
        return None
    out = []
    for spec in specs:
        grid = tm.grid(span_s, points, spec.since(tm))
        out.append((grid - tm.t_latest, *spec.columns(tm, grid)))
    return out


def headings(tm: Telemetry, specs: tuple[PlotSpec, ...]) -> list[str]:
    """Each plot's title as it should read now (call with tm.lock held)."""
    return [spec.heading(tm) for spec in specs]


def x_scale(span_s: float) -> dict:
    """The x axis fixed to the window, so a plot whose data is younger than the window does not stretch it."""
    return {"x": {"time": False, "auto": False, "range": [-span_s, 0.0]}}


def scales(spec: PlotSpec, span_s: float) -> dict:
    """The plot's uPlot scales: x fixed to the window; y logarithmic where the spec says so."""
    return {**x_scale(span_s), **({"y": {"distr": 3, "log": 10}} if spec.log_y else {})}


def uplot_options(spec: PlotSpec, span_s: float) -> dict:
    """Keyword arguments of GuiApi.add_uplot for one plot (its data is set on the first refresh)."""
    return dict(series=({"label": "s"}, *spec.series), title=spec.title, scales=scales(spec, span_s),
                axes=({"label": "s before latest"}, {"size": 64}), aspect=2.2,
                legend={"show": True, "live": False})
