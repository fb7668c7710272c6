"""`rate-slew` (thesis 5.3.3, Table 6.1): from rest, command a rate about SBF-Z and the attitudes that go with it
(re-commanded every period along the ramp); the EM must turn at that rate."""

from __future__ import annotations

from typing import Any

import numpy as np

from sessions.procedures.base import (
    ANGLE, ATT_TOL, DURATION, Initial, PERIOD, Param, Procedure, RATE_TOL, SPIN, TIMEOUT,
)
from sessions.procedures.control import angle_error, close_loop, hold, track


class RateSlew(Procedure):
    name = "rate-slew"
    needs_thrusters = True
    summary = "slew at a commanded rate, the attitude command ramping with it"
    thesis = "5.3.3, Table 6.1"
    params = (
        Param("start_deg", 0.0, "deg", "initial attitude about SBF-Z", ANGLE),
        Param("rate_deg_s", 0.5, "deg/s", "commanded rate about SBF-Z", SPIN),
        Param("spinup_timeout_s", 120.0, "s", "the rate must be reached by then", TIMEOUT),
        Param("hold_s", 60.0, "s", "then kept this long", DURATION),
        Param("cmd_period_s", 1.0, "s", "how often the ramped attitude command is sent", PERIOD),
        Param("rate_tol_deg_s", 0.05, "deg/s", "mean rate error allowed while slewing", RATE_TOL),
        Param("att_tol_deg", 5.0, "deg", "largest lag behind the ramped attitude allowed", ATT_TOL),
    )

    def initial(self, p: dict[str, Any]) -> Initial:
        return Initial(angle_deg=p["start_deg"])

    def run(self, ctx, p: dict[str, Any]) -> None:
        self.prepare(ctx, p)
        rate = p["rate_deg_s"]
        t0, a0 = ctx.now(), ctx.angle_deg
        ramp = lambda: a0 + rate * (ctx.now() - t0)  # noqa: E731
        close_loop(ctx, a0, rate)
        ctx.step("spin up", f"to {rate:g} deg/s")
        reached = track(ctx, ramp, rate, lambda: abs(ctx.rate_deg_s - rate) < p["rate_tol_deg_s"],
                        p["spinup_timeout_s"], p["cmd_period_s"])
        ctx.check("rate reached", reached, f"after {ctx.now() - t0:.1f} s, rate {ctx.rate_deg_s:.3f} deg/s")
        ctx.step("slew", f"{p['hold_s']:g} s at {rate:g} deg/s")
        lag, rates = hold(ctx, p["hold_s"], angle_error(ctx, ramp), lambda: ctx.rate_deg_s - rate,
                          every_s=p["cmd_period_s"], each=lambda: ctx.attitude_command(ramp(), rate))
        mean_err = float(np.mean(np.abs(rates))) if rates.size else float("nan")
        worst_lag = float(np.abs(lag).max()) if lag.size else float("nan")
        ctx.check("rate held", mean_err < p["rate_tol_deg_s"], f"mean |rate error| {mean_err:.3f} deg/s")
        ctx.check("attitude tracked", worst_lag < p["att_tol_deg"], f"max |lag| {worst_lag:.2f} deg")
