"""`sun-tracking` (thesis 5.3.4, Table 6.1): the lamp moves on a circle around the EM; the EM must keep face 3 (-X)
toward it. The thesis notes the FSW has no such mode, so the testbed does the guidance: every period it commands
the attitude that points face 3 at the lamp's current azimuth and the lamp's rate as the body rate.

Geometry: at angle theta about +Z the -X face looks along azimuth theta + 180, so the target is azimuth - 180.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sessions.metrics import rms, wrap180
from sessions.procedures.base import Initial, Param, Procedure
from sessions.procedures.control import angle_error, close_loop, hold, track


class SunTracking(Procedure):
    name = "sun-tracking"
    summary = "keep face 3 toward a lamp moving on a circle"
    thesis = "5.3.4, Table 6.1"
    params = (
        Param("lamp_rate_deg_s", 0.2, "deg/s", "lamp speed along its circle"),
        Param("acquire_timeout_s", 120.0, "s", "the EM must face the lamp by then"),
        Param("track_s", 300.0, "s", "tracking time judged"),
        Param("cmd_period_s", 1.0, "s", "how often the pointing command is sent"),
        Param("att_tol_deg", 5.0, "deg", "RMS pointing error allowed"),
    )

    def initial(self, p: dict[str, Any]) -> Initial:
        return Initial()

    def run(self, ctx, p: dict[str, Any]) -> None:
        self.prepare(ctx, p)
        rate = p["lamp_rate_deg_s"]
        ctx.step("lamp", f"circle from azimuth 180 deg at {rate:g} deg/s")
        ctx.lamp(mode="circle", azimuth_deg=180.0, rate_deg_s=rate)

        def target() -> float:  # face 3 on the lamp, taken the short way from where the EM is now
            az = ctx.lamp_state.azimuth_deg if ctx.lamp_state else 180.0
            return ctx.angle_deg + float(wrap180(az - 180.0 - ctx.angle_deg))

        err = angle_error(ctx, target)
        close_loop(ctx, target(), rate)
        t0 = ctx.now()
        ctx.step("acquire", f"face 3 within {p['att_tol_deg']:g} deg of the lamp")
        acquired = track(ctx, target, rate, lambda: abs(err()) < p["att_tol_deg"], p["acquire_timeout_s"],
                         p["cmd_period_s"])
        ctx.check("lamp acquired", acquired, f"after {ctx.now() - t0:.1f} s, pointing error {err():.2f} deg")
        ctx.step("track", f"{p['track_s']:g} s")
        errors, _ = hold(ctx, p["track_s"], err, lambda: ctx.rate_deg_s - rate, every_s=p["cmd_period_s"],
                         each=lambda: ctx.attitude_command(target(), rate))
        e_rms = rms(errors)
        ctx.check("tracked", e_rms is not None and e_rms < p["att_tol_deg"],
                  f"RMS pointing error {e_rms if e_rms is not None else math.nan:.2f} deg, "
                  f"max {float(np.abs(errors).max()) if errors.size else math.nan:.2f} deg")
        ctx.lamp(mode="fixed", azimuth_deg=ctx.lamp_state.azimuth_deg if ctx.lamp_state else 180.0)
