"""`rate-nulling` (thesis 5.3.1, Table 6.1): from an arbitrary spin, command an attitude and zero body rates; the
ADCS must null the rate and hold the EM still."""

from __future__ import annotations

from typing import Any

from sessions.procedures.base import Initial, Param, Procedure
from sessions.procedures.control import close_loop, hold


class RateNulling(Procedure):
    name = "rate-nulling"
    summary = "null an initial spin and hold the commanded attitude"
    thesis = "5.3.1, Table 6.1"
    params = (
        Param("initial_rate_deg_s", 2.0, "deg/s", "the spin the EM starts with"),
        Param("target_deg", 0.0, "deg", "commanded attitude about SBF-Z"),
        Param("null_timeout_s", 300.0, "s", "the rate must be nulled by then (1 uN m brakes 2 deg/s in ~80 s)"),
        Param("hold_s", 60.0, "s", "then held at rest this long"),
        Param("rate_tol_deg_s", 0.05, "deg/s", "rate that counts as nulled"),
        Param("hold_tol_deg", 2.0, "deg", "largest angle swing allowed while holding"),
    )

    def initial(self, p: dict[str, Any]) -> Initial:
        return Initial(rate_deg_s=p["initial_rate_deg_s"])

    def run(self, ctx, p: dict[str, Any]) -> None:
        self.prepare(ctx, p)
        close_loop(ctx, p["target_deg"], 0.0)
        t0 = ctx.now()
        ctx.step("null rate", f"until |rate| < {p['rate_tol_deg_s']:g} deg/s")
        nulled = ctx.wait_for(lambda: abs(ctx.rate_deg_s) < p["rate_tol_deg_s"], p["null_timeout_s"], "rate nulled")
        ctx.check("rate nulled", nulled, f"after {ctx.now() - t0:.1f} s, rate {ctx.rate_deg_s:.3f} deg/s")
        ctx.step("hold", f"{p['hold_s']:g} s at rest")
        angles, rates = hold(ctx, p["hold_s"], lambda: ctx.angle_deg, lambda: ctx.rate_deg_s)
        swing = float(angles.max() - angles.min()) if angles.size else float("nan")
        worst = float(abs(rates).max()) if rates.size else float("nan")
        ctx.check("held at rest", swing < p["hold_tol_deg"] and worst < p["rate_tol_deg_s"],
                  f"angle swing {swing:.2f} deg, max |rate| {worst:.3f} deg/s, at {ctx.angle_deg:.1f} deg "
                  f"(commanded {p['target_deg']:g})")
