"""`hil identify --report DIR`: the fit of one session as an HTML page and a PNG per plot, so an operator can see
that the model explains the angle (white residuals, no structure left around the firings) before trusting a number."""

from __future__ import annotations

import html
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sessions.identify import Identification, Inputs, _fmt  # noqa: E402


def write_report(res: Identification, inp: Inputs, session: str, out: Path) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    plots = {
        "angle.png": ("Measured angle about SBF-Z", lambda ax: (
            ax.plot(inp.t, np.degrees(inp.angle_rad), ".", ms=1), ax.set(ylabel="angle (deg)"))),
        "residuals.png": ("Residuals: measurement minus one-step prediction", lambda ax: (
            ax.plot(res.t, res.residuals_deg, ".", ms=1), ax.set(ylabel="residual (deg)"))),
        "commands.png": ("Thruster commands", lambda ax: (
            [ax.step(inp.cmd_t, inp.cmd[:, i], where="post", label=f"thruster {i}") for i in range(inp.cmd.shape[1])],
            ax.set(ylabel="command (fraction)", ylim=(-0.05, 1.05)), ax.legend())),
        "disturbance.png": ("Random-walk torque (filtered estimate)", lambda ax: (
            ax.plot(res.t, res.disturbance_Nm * 1e9), ax.set(ylabel="torque (nN m)"))),
    }
    for name, (title, draw) in plots.items():
        fig, ax = plt.subplots(figsize=(9, 3.2))
        draw(ax)
        ax.set(title=title, xlabel="testbed time (s)")
        ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(out / name, dpi=90)
        plt.close(fig)
    rows = [(f"thruster {t['index']} torque", _fmt(t["torque_Nm"]), t["torque_Nm"]["note"]) for t in res.thrusters]
    rows += [(f"thruster {t['index']} efficiency", _fmt(t["efficiency"]), "") for t in res.thrusters]
    rows += [("constant torque", _fmt(res.constant_torque), res.constant_torque.note),
             ("yaw stiffness", _fmt(res.stiffness), res.stiffness.note),
             ("random-walk torque", _fmt(res.random_walk), res.random_walk.note),
             ("camera noise", f"{res.camera_noise_deg:.4g} deg", f"{res.outliers} outlier(s) dropped")]
    table = "".join(f"<tr><td>{html.escape(a)}</td><td>{html.escape(b)}</td><td>{html.escape(c)}</td></tr>"
                    for a, b, c in rows)
    imgs = "".join(f'<h3>{html.escape(t)}</h3><img src="{n}">' for n, (t, _) in plots.items())
    page = (f"<!doctype html><meta charset=utf-8><title>identify {html.escape(session)}</title>"
            f"<h1>Torque identification: {html.escape(session)}</h1>"
            f"<p>{res.measurements} angle measurements ({html.escape(res.angle_source)}) over {res.duration_s:.0f} s, "
            f"I_zz {res.inertia_kgm2:.4g} kg m^2. Values with 95 % intervals.</p>"
            f"<table border=1 cellpadding=4><tr><th>quantity</th><th>estimate</th><th>note</th></tr>{table}</table>"
            f"{imgs}")
    index = out / "index.html"
    index.write_text(page)
    return index
