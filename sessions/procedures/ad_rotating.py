"""`ad-rotating`: attitude determination while the EM turns at a near-constant rate (thesis 5.2.3).

The thesis could not show convergence: with sun sensors on two of the four side faces a sun vector exists in at
most a quarter of each turn, and the UKF updates only on a full quaternion. The same criteria as ad-static are
applied, so this procedure is the yardstick a better filter (6.1.4) will be measured with; the sun-vector
availability it saw is reported with the verdict.
"""

from __future__ import annotations

from typing import Any

from sessions.procedures.ad_static import AdStatic, observe_attitude_determination
from sessions.procedures.base import Initial, Param


class AdRotating(AdStatic):
    name = "ad-rotating"
    summary = "attitude determination at constant rotation: EM spinning, no thrusters, filter judged as ad-static"
    thesis = "5.2.3"
    params = (Param("rate_deg_s", 5.0, "deg/s", "rotation rate about SBF-Z (below the 45 deg/s sun-sensor blindness)",
                    (-45.0, 45.0)),
              *AdStatic.params)

    def initial(self, p: dict[str, Any]) -> Initial:
        return Initial(angle_deg=p["angle_deg"], rate_deg_s=p["rate_deg_s"])

    def run(self, ctx, p: dict[str, Any]) -> None:
        self.prepare(ctx, p)
        ctx.step("estimator on", "use_attitude_kf = 1")
        ctx.command("ESTIMATOR", 1)
        valid0, all0 = ctx.sun_cycles
        observe_attitude_determination(ctx, p)
        valid, cycles = ctx.sun_cycles[0] - valid0, ctx.sun_cycles[1] - all0
        ctx.note(f"sun vector valid in {valid / max(cycles, 1):.0%} of {cycles} cycles (thesis: at most 25 %)")
