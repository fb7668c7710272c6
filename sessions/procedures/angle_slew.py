"""`angle-slew` (thesis 5.3.2, Table 6.1): from rest, command another attitude with zero rates; the EM must turn
to it and stay there."""

from __future__ import annotations

from typing import Any

from sessions.procedures.base import ANGLE, ATT_TOL, DURATION, Initial, Param, Procedure, RATE_TOL, TIMEOUT
from sessions.procedures.control import close_loop, settle_and_hold


class AngleSlew(Procedure):
    name = "angle-slew"
    needs_thrusters = True
    summary = "slew through a commanded angle and hold it"
    thesis = "5.3.2, Table 6.1"
    params = (
        Param("start_deg", 0.0, "deg", "initial attitude about SBF-Z", ANGLE),
        Param("target_deg", 30.0, "deg", "commanded attitude about SBF-Z", ANGLE),
        Param("settle_timeout_s", 300.0, "s", "the slew must have settled by then", TIMEOUT),
        Param("hold_s", 30.0, "s", "then held this long", DURATION),
        Param("att_tol_deg", 2.0, "deg", "angle error that counts as arrived (camera truth is ~1 deg)", ATT_TOL),
        Param("rate_tol_deg_s", 0.05, "deg/s", "rate that counts as at rest", RATE_TOL),
    )

    def initial(self, p: dict[str, Any]) -> Initial:
        return Initial(angle_deg=p["start_deg"])

    def run(self, ctx, p: dict[str, Any]) -> None:
        self.prepare(ctx, p)
        close_loop(ctx, p["target_deg"], 0.0)
        settle_and_hold(ctx, p, p["target_deg"], ctx.now())
