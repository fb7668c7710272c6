"""`hil analyze --report DIR`: one HTML page with the figures of one or more sessions and a PNG of every plot.

Several sessions share each plot (one line each, labelled by file name), so runs are compared at a glance: two
seeds, two filter versions, the simulation against the chamber.
"""

from __future__ import annotations

import html
import json
from pathlib import Path
from typing import Any, Callable

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sessions.analysis import ATT_CONVERGED_DEG, RATE_CONVERGED_DEG_S, Series, errors  # noqa: E402

Run = tuple[str, Series, dict[str, Any]]  # label, series, summary
SEVERITY_Y = {"debug": 0, "info": 1, "warning": 2, "error": 3, "critical": 4}


def _plot_ad_error(ax, runs: list[Run]) -> None:
    for label, s, _ in runs:
        ax.semilogy(s.est_t, np.maximum(errors(s)["att_err_deg"], 1e-3), label=label)
    ax.axhline(ATT_CONVERGED_DEG, color="k", ls=":", lw=0.8)
    ax.set(ylabel="attitude error (deg)", title="Attitude determination error (estimate vs truth)")


def _plot_rate_error(ax, runs: list[Run]) -> None:
    for label, s, _ in runs:
        ax.semilogy(s.est_t, np.maximum(errors(s)["rate_err_deg_s"], 1e-4), label=label)
    ax.axhline(RATE_CONVERGED_DEG_S, color="k", ls=":", lw=0.8)
    ax.set(ylabel="rate error (deg/s)", title="Body rate determination error")


def _plot_angles(ax, runs: list[Run]) -> None:
    for label, s, _ in runs:
        line, = ax.plot(s.truth_t, s.truth_angle, label=f"{label} truth")
        ax.plot(s.est_t, errors(s)["est_angle_deg"], ".", ms=2, color=line.get_color(), label=f"{label} estimate")
    ax.set(ylabel="angle about SBF-Z (deg)", title="Truth and estimated angle")


def _plot_control(ax, runs: list[Run]) -> None:
    for label, s, _ in runs:
        ax.plot(s.ctl_t, errors(s)["ctl_err_deg"], label=label)
        if s.closed_loop_t is not None:
            ax.axvline(s.closed_loop_t, color="k", ls=":", lw=0.8)
    ax.set(ylabel="truth - command (deg)", title="Control error (dotted: control law on)")


def _plot_thrusters(ax, runs: list[Run]) -> None:
    for label, s, _ in runs:
        for i in range(s.thr_levels.shape[1] if s.thr_t.size else 0):
            if np.any(s.thr_levels[:, i]):
                ax.step(s.thr_t, s.thr_levels[:, i], where="post", label=f"{label} thruster {i}")
    ax.set(ylabel="command (fraction of full)", ylim=(-0.05, 1.05), title="Thruster commands")


def _plot_sun(ax, runs: list[Run]) -> None:
    for k, (label, s, _) in enumerate(runs):
        ax.step(s.sun_t, s.sun_valid.astype(float) * 0.8 + 1.1 * k, where="post", label=label)
    ax.set(ylabel="sun vector valid", yticks=[], title="Sun-vector availability")


def _plot_covariance(ax, runs: list[Run]) -> None:
    for label, s, _ in runs:
        ax.semilogy(s.est_t, np.maximum(s.cov_trace, 1e-12), label=label)
    ax.set(ylabel="trace", title="Filter covariance trace")


def _plot_events(ax, runs: list[Run]) -> None:
    for k, (label, s, _) in enumerate(runs):
        t = [e["t"] for e in s.events]
        y = [SEVERITY_Y.get(e["severity"], 0) + 0.15 * k for e in s.events]
        ax.plot(t, y, "o", ms=4, label=label)
    ax.set(yticks=list(SEVERITY_Y.values()), yticklabels=list(SEVERITY_Y), title="Events by severity")


PLOTS: dict[str, Callable] = {
    "attitude_error": _plot_ad_error, "rate_error": _plot_rate_error, "angle": _plot_angles,
    "control_error": _plot_control, "thrusters": _plot_thrusters, "sun_availability": _plot_sun,
    "covariance": _plot_covariance, "events": _plot_events,
}


def write_report(runs: list[Run], out: Path) -> Path:
    """Write `out/index.html` and `out/<plot>.png`; returns the HTML path."""
    out.mkdir(parents=True, exist_ok=True)
    figures = []
    for name, draw in PLOTS.items():
        fig, ax = plt.subplots(figsize=(9, 3.6))
        draw(ax, runs)
        ax.set_xlabel("testbed time (s)")
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="best")
        fig.tight_layout()
        fig.savefig(out / f"{name}.png", dpi=90)
        plt.close(fig)
        figures.append(name)
    rows = "".join(_summary_row(label, summ) for label, _, summ in runs)
    events = "".join(f"<tr><td>{html.escape(label)}</td><td>{e['t']:.2f}</td><td>{e['severity']}</td>"
                     f"<td>{html.escape(e['node'])}</td><td>{html.escape(e['kind'])}</td>"
                     f"<td>{html.escape(e['text'])}</td></tr>"
                     for label, s, _ in runs for e in s.events if e["severity"] != "debug")
    page = f"""<!doctype html><html><head><meta charset="utf-8"><title>TSat HIL session report</title>
<style>body{{font-family:sans-serif;margin:1.5em}} table{{border-collapse:collapse;font-size:13px}}
td,th{{border:1px solid #ccc;padding:3px 6px}} img{{max-width:100%}}</style></head><body>
<h1>TSat HIL session report</h1>
<table><tr><th>session</th><th>procedure</th><th>verdict</th><th>duration s</th><th>AD error rms / final deg</th>
<th>AD converged s</th><th>rate error final deg/s</th><th>rate converged s</th><th>control error final deg</th>
<th>settling s</th><th>impulse fraction s</th><th>messages</th></tr>{rows}</table>
{''.join(f'<h2>{n.replace("_", " ")}</h2><img src="{n}.png" alt="{n}">' for n in figures)}
<h2>events</h2><table><tr><th>session</th><th>t</th><th>severity</th><th>node</th><th>kind</th><th>text</th></tr>
{events}</table>
<h2>figures (JSON)</h2><pre>{html.escape(json.dumps([{k: v for k, v in s.items() if k not in ('events', 'messages')}
                                                    for _, _, s in runs], indent=1))}</pre>
</body></html>"""
    index = out / "index.html"
    index.write_text(page)
    return index


def _fmt(x: Any, digits: int = 3) -> str:
    return "-" if x is None else (f"{x:.{digits}g}" if isinstance(x, float) else html.escape(str(x)))


def _summary_row(label: str, s: dict[str, Any]) -> str:
    ad, rd, c = s["attitude_determination"], s["rate_determination"], s["control"]
    impulse = ", ".join(f"{k}: {v:.3g}" for k, v in s["thrusters"]["impulse_fraction_s"].items())
    cells = [label, s["procedure"], s["verdict"], s["duration_s"], f"{_fmt(ad['error_deg_rms'])} / "
             f"{_fmt(ad['error_deg_final'])}", ad["converged_s"], rd["error_deg_s_final"], rd["converged_s"],
             c["error_deg_final"], c["settling_s"], impulse or "-", s["messages"]["count"]]
    return "<tr>" + "".join(f"<td>{_fmt(c)}</td>" for c in cells) + "</tr>"
