"""`rate-nulling` (thesis 5.3.1, Table 6.1): from an arbitrary spin, command an attitude and zero body rates; the
ADCS must null the rate, then "position the engineering model with zero body rates in the commanded attitude"
(it has turned on while braking: 2 deg/s at 1 uN m takes ~80 s and ~80 deg) and hold it there."""

from __future__ import annotations

from typing import Any

from sessions.procedures.base import ANGLE, ATT_TOL, DURATION, Initial, Param, Procedure, RATE_TOL, SPIN, TIMEOUT
from sessions.procedures.control import close_loop, settle_and_hold


class RateNulling(Procedure):
    name = "rate-nulling"
    needs_thrusters = True
    summary = "null an initial spin and hold the commanded attitude"
    thesis = "5.3.1, Table 6.1"
    params = (
        Param("initial_rate_deg_s", 2.0, "deg/s", "the spin the EM starts with", SPIN),
        Param("target_deg", 0.0, "deg", "commanded attitude about SBF-Z", ANGLE),
        Param("null_timeout_s", 300.0, "s", "the rate must be nulled by then (1 uN m brakes 2 deg/s in ~80 s)",
              TIMEOUT),
        Param("settle_timeout_s", 600.0, "s", "then it must be at rest on the commanded attitude by this time",
              TIMEOUT),
        Param("hold_s", 60.0, "s", "and hold it this long", DURATION),
        Param("rate_tol_deg_s", 0.05, "deg/s", "rate that counts as nulled", RATE_TOL),
        Param("att_tol_deg", 2.0, "deg", "angle error that counts as on target (camera truth is ~1 deg)", ATT_TOL),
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
        settle_and_hold(ctx, p, p["target_deg"], t0)
