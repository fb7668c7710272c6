"""`ad-static`: the static attitude-determination test of thesis 5.2.1-5.2.2.

The EM hangs still with face 3 (-X) toward the lamp and the field fed along +Z; no thrusters; the filter starts from
whatever estimate it has and must converge to the truth (the thesis saw ~100 s at 2 Hz over 5 minutes).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bridge.attitude import converged_s
from sessions.procedures.base import ANGLE, ATT_TOL, DAY_S, DURATION, Initial, Param, Procedure, RATE_TOL


class AdStatic(Procedure):
    name = "ad-static"
    summary = "static attitude determination: EM at rest, face 3 toward the lamp, filter must converge"
    thesis = "5.2.1, 5.2.2"
    params = (
        Param("duration_s", 300.0, "s", "observation time (thesis: 5 min)", (1.0, DAY_S)),
        Param("angle_deg", 0.0, "deg", "EM angle about SBF-Z (0: face 3 toward a lamp at azimuth 180)", ANGLE),
        Param("att_tol_deg", 1.0, "deg", "attitude error that counts as converged", ATT_TOL),
        Param("rate_tol_deg_s", 0.05, "deg/s", "rate error that counts as converged", RATE_TOL),
        Param("converge_by_s", 200.0, "s", "both errors must stay converged from this time on (thesis: ~100 s)",
              DURATION),
    )

    def initial(self, p: dict[str, Any]) -> Initial:
        return Initial(angle_deg=p["angle_deg"])

    def problems(self, p: dict[str, Any]) -> str:
        if p["converge_by_s"] > p["duration_s"]:
            return (f"converge_by_s ({p['converge_by_s']:g} s) is after the observation ends "
                    f"(duration_s {p['duration_s']:g} s)")
        return ""

    def run(self, ctx, p: dict[str, Any]) -> None:
        self.prepare(ctx, p)
        ctx.step("estimator on", "use_attitude_kf = 1")
        ctx.command("ESTIMATOR", 1)
        observe_attitude_determination(ctx, p)


def observe_attitude_determination(ctx, p: dict[str, Any]) -> None:
    """Watch the estimate for `duration_s` and judge its convergence against the truth (ad-static, ad-rotating)."""
    t0 = ctx.now()
    ctx.step("observe", f"{p['duration_s']:g} s of estimates against the truth")
    ctx.wait(p["duration_s"])
    t, att, rate = ctx.error_series(since=t0)
    ctx.step("judge", f"{t.size} estimates")
    for what, err, tol, unit in (("attitude", att, p["att_tol_deg"], "deg"),
                                 ("rate", rate, p["rate_tol_deg_s"], "deg/s")):
        conv = converged_s(t, np.abs(err) < tol, t0)
        final = f"final error {abs(err[-1]):.3g} {unit}" if err.size else "no estimates"
        ctx.check(f"{what} converged", conv is not None and conv <= p["converge_by_s"],
                  f"below {tol:g} {unit} from {conv:.1f} s, {final}" if conv is not None else f"never, {final}")
