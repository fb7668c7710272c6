"""`angle-slew` (thesis 5.3.2, Table 6.1): from rest, command another attitude with zero rates; the EM must turn
to it and stay there."""

from __future__ import annotations

from typing import Any

from sessions.procedures.base import Initial, Param, Procedure
from sessions.procedures.control import angle_error, close_loop, hold, settle_params


class AngleSlew(Procedure):
    name = "angle-slew"
    summary = "slew through a commanded angle and hold it"
    thesis = "5.3.2, Table 6.1"
    params = (
        Param("start_deg", 0.0, "deg", "initial attitude about SBF-Z"),
        Param("target_deg", 30.0, "deg", "commanded attitude about SBF-Z"),
        Param("settle_timeout_s", 300.0, "s", "the slew must have settled by then"),
        Param("hold_s", 30.0, "s", "then held this long"),
        Param("att_tol_deg", 2.0, "deg", "angle error that counts as arrived (camera truth is ~1 deg)"),
        Param("rate_tol_deg_s", 0.05, "deg/s", "rate that counts as at rest"),
    )

    def initial(self, p: dict[str, Any]) -> Initial:
        return Initial(angle_deg=p["start_deg"])

    def run(self, ctx, p: dict[str, Any]) -> None:
        self.prepare(ctx, p)
        close_loop(ctx, p["target_deg"], 0.0)
        err = angle_error(ctx, p["target_deg"])
        t0 = ctx.now()
        ctx.step("slew", settle_params(p))
        settled = ctx.wait_for(lambda: abs(err()) < p["att_tol_deg"] and abs(ctx.rate_deg_s) < p["rate_tol_deg_s"],
                               p["settle_timeout_s"], "slew settled")
        ctx.check("settled", settled, f"after {ctx.now() - t0:.1f} s, error {err():.2f} deg, "
                                      f"rate {ctx.rate_deg_s:.3f} deg/s")
        ctx.step("hold", f"{p['hold_s']:g} s on target")
        errors, _ = hold(ctx, p["hold_s"], err, lambda: ctx.rate_deg_s)
        worst = float(abs(errors).max()) if errors.size else float("nan")
        ctx.check("held on target", worst < p["att_tol_deg"], f"max |error| {worst:.2f} deg")
