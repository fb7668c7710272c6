"""`sun-tracking` (thesis 5.3.4, Table 6.1): the lamp moves on a circle around the EM; the EM must keep face 3 (-X)
toward it. The thesis notes the FSW has no such mode, so the testbed does the guidance, every period.

Geometry: at angle theta about +Z the -X face looks along azimuth theta + 180, so the true target is azimuth - 180.
Frames: the FSW takes the Sun as fixed in its reference frame (its sun ephemeris is the lamp where it stood at the
start, `fsw_sun_azimuth_deg`); once the lamp moves, every attitude the FSW estimates is relative to the lamp,
off by the lamp's travel. So the command sent is the true target moved into the FSW's frame (target - travel), and
the body-rate command is the lamp's rate; the verdict is judged on the true pointing error, against the lamp's
reported azimuth.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from bridge.attitude import wrap
from sessions.metrics import rms
from sessions.procedures.base import ANGLE, ATT_TOL, DAY_S, Initial, PERIOD, Param, Procedure, TIMEOUT
from sessions.procedures.control import angle_error, close_loop, hold, track


class SunTracking(Procedure):
    name = "sun-tracking"
    needs_thrusters = True
    summary = "keep face 3 toward a lamp moving on a circle"
    thesis = "5.3.4, Table 6.1"
    params = (
        Param("lamp_rate_deg_s", 0.2, "deg/s", "lamp speed along its circle", (-10.0, 10.0)),
        Param("acquire_timeout_s", 120.0, "s", "the EM must face the lamp by then", TIMEOUT),
        Param("track_s", 300.0, "s", "tracking time judged", (1.0, DAY_S)),
        Param("cmd_period_s", 1.0, "s", "how often the pointing command is sent", PERIOD),
        Param("att_tol_deg", 5.0, "deg", "RMS pointing error allowed", ATT_TOL),
        Param("fsw_sun_azimuth_deg", 180.0, "deg", "lamp azimuth the FSW's sun reference stands for (the start)",
              ANGLE),
    )

    def initial(self, p: dict[str, Any]) -> Initial:
        return Initial(lamp_azimuth_deg=p["fsw_sun_azimuth_deg"])

    def run(self, ctx, p: dict[str, Any]) -> None:
        self.prepare(ctx, p)
        rate = p["lamp_rate_deg_s"]
        ctx.step("lamp", f"circle from azimuth {p['fsw_sun_azimuth_deg']:g} deg at {rate:g} deg/s")
        ctx.lamp(mode="circle", azimuth_deg=p["fsw_sun_azimuth_deg"], rate_deg_s=rate)

        def azimuth() -> float:
            return ctx.lamp_state.azimuth_deg if ctx.lamp_state else p["fsw_sun_azimuth_deg"]

        def target() -> float:  # face 3 on the lamp, taken the short way from where the EM is now
            return ctx.angle_deg + wrap(azimuth() - 180.0 - ctx.angle_deg, 360.0)

        def command() -> float:  # the same attitude in the FSW's lamp-relative frame
            return target() - wrap(azimuth() - p["fsw_sun_azimuth_deg"], 360.0)

        err = angle_error(ctx, target)
        close_loop(ctx, command(), rate)
        t0 = ctx.now()
        ctx.step("acquire", f"face 3 within {p['att_tol_deg']:g} deg of the lamp")
        acquired = track(ctx, command, rate, lambda: abs(err()) < p["att_tol_deg"], p["acquire_timeout_s"],
                         p["cmd_period_s"])
        ctx.check("lamp acquired", acquired, f"after {ctx.now() - t0:.1f} s, pointing error {err():.2f} deg")
        ctx.step("track", f"{p['track_s']:g} s")
        errors, _ = hold(ctx, p["track_s"], err, lambda: ctx.rate_deg_s - rate, every_s=p["cmd_period_s"],
                         each=lambda: ctx.attitude_command(command(), rate))
        e_rms = rms(errors)
        ctx.check("tracked", e_rms is not None and e_rms < p["att_tol_deg"],
                  f"RMS pointing error {e_rms if e_rms is not None else math.nan:.2f} deg, "
                  f"max {float(np.abs(errors).max()) if errors.size else math.nan:.2f} deg")
        ctx.lamp(mode="fixed", azimuth_deg=azimuth())
