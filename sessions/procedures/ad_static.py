"""`ad-static`: the static attitude-determination test of thesis 5.2.1-5.2.2.

The EM hangs still with face 3 (-X) toward the lamp and the field fed along +Z; no thrusters. As in the thesis, the
filter is initialised "with arbitrary estimates of the body rates and attitude quaternion" (5.2.1) and must
converge to the truth from there (the thesis saw ~100 s at 2 Hz over 5 minutes, Fig. 5-6). The filter starts when
the FSW boots with that estimate (fswparam's att_quat0/body_rates0, A.7): the embedded testbed boots the virtual EM
with the estimate of `initial_estimate` (sessions/embedded.py); on a live rig the operator boots the EM's FSW with
one. Convergence is timed from the first estimate seen (the filter's start on a freshly booted EM). The first
update already pulls the attitude onto the TRIAD measurement (Q0 is the covariance of an arbitrary attitude); what
takes long is the body rates, which only the gyros correct.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from bridge.attitude import converged_s
from rig.em import mult_quat, properize, quat_z
from sessions.procedures.base import ANGLE, ATT_TOL, DAY_S, DURATION, Initial, Param, Procedure, RATE_TOL

ESTIMATE_ERROR_DRAW_DEG = (90.0, 180.0)  # attitude error of a drawn initial estimate: far from the truth
RATE_ERROR_DRAW_DEG_S = (0.5, 1.0)  # and its body-rate error (the gyros' turn-on bias is ~0.2 deg/s)


def _unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


class AdStatic(Procedure):
    name = "ad-static"
    summary = "static attitude determination: EM at rest, face 3 toward the lamp, filter must converge"
    thesis = "5.2.1, 5.2.2"
    params = (
        Param("duration_s", 300.0, "s", "observation time from the filter's start (thesis: 5 min)", (1.0, DAY_S)),
        Param("angle_deg", 0.0, "deg", "EM angle about SBF-Z (0: face 3 toward a lamp at azimuth 180)", ANGLE),
        Param("att_tol_deg", 1.0, "deg", "attitude error that counts as converged", ATT_TOL),
        Param("rate_tol_deg_s", 0.05, "deg/s", "rate error that counts as converged", RATE_TOL),
        Param("converge_by_s", 200.0, "s", "both errors must stay converged from this time on (thesis: ~100 s)",
              DURATION),
        Param("estimate_error_deg", -1.0, "deg",
              "attitude error of the filter's initial estimate, about an axis drawn from the seed "
              f"(negative: drawn from the seed, {ESTIMATE_ERROR_DRAW_DEG[0]:g}-{ESTIMATE_ERROR_DRAW_DEG[1]:g} deg)",
              (-1.0, 180.0)),
        Param("estimate_rate_error_deg_s", -1.0, "deg/s",
              "body-rate error of the initial estimate, along a direction drawn from the seed "
              f"(negative: drawn, {RATE_ERROR_DRAW_DEG_S[0]:g}-{RATE_ERROR_DRAW_DEG_S[1]:g} deg/s)", (-1.0, 20.0)),
    )

    def initial(self, p: dict[str, Any]) -> Initial:
        return Initial(angle_deg=p["angle_deg"])

    def initial_estimate(self, p: dict[str, Any], seed: int) -> tuple[np.ndarray, np.ndarray]:
        """(att_quat0, body_rates0 in rad/s) the FSW boots with: the truth at the start, turned by the estimate
        error about an axis drawn from `seed`, and a rate error along another drawn direction."""
        rng = np.random.default_rng([seed, 5021])  # 5.2.1
        ini = self.initial(p)
        axis, rate_dir = _unit(rng), _unit(rng)
        err_deg, rate_err = rng.uniform(*ESTIMATE_ERROR_DRAW_DEG), rng.uniform(*RATE_ERROR_DRAW_DEG_S)
        if p["estimate_error_deg"] >= 0:
            err_deg = p["estimate_error_deg"]
        if p["estimate_rate_error_deg_s"] >= 0:
            rate_err = p["estimate_rate_error_deg_s"]
        half = math.radians(err_deg) / 2.0
        q0 = properize(mult_quat(np.array([*(math.sin(half) * axis), math.cos(half)]), quat_z(math.radians(ini.angle_deg))))
        w0 = np.array([0.0, 0.0, math.radians(ini.rate_deg_s)]) + math.radians(rate_err) * rate_dir
        return q0, w0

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
    """Judge the filter's convergence from its first estimate over `duration_s` (ad-static, ad-rotating). The first
    estimate is the first one stamped at or after the estimator was switched on (just before this is called):
    one the EM sent at boot, at the same instant as the first truth, may arrive before or after it, and must not
    decide when the observation starts (fast mode is repeatable for a seed)."""
    switched_on = ctx.now()
    t, att, rate = ctx.error_series(since=switched_on)
    t0 = float(t[0]) if t.size else switched_on
    ctx.step("observe", f"{p['duration_s']:g} s of estimates against the truth from the filter's start at "
                        f"{t0:.1f} s")
    ctx.wait(max(0.0, t0 + p["duration_s"] - ctx.now()))
    t, att, rate = ctx.error_series(since=t0)
    ctx.step("judge", f"{t.size} estimates")
    if t.size:  # the telemetry of the first cycle is already after one measurement update
        ctx.note(f"first estimate (after one update) {att[0]:.1f} deg and {rate[0]:.3f} deg/s off")
    # A filter gone NaN (the listing's TRIAD at 180 deg) sends no estimate: judging what came before would pass it.
    last = float(t[-1]) if t.size else t0
    ctx.check("estimates to the end", last >= t0 + p["duration_s"] - p["telemetry_timeout_s"],
              f"{t.size} estimates, the last at {last - t0:.1f} s of {p['duration_s']:g} s"
              + ("" if last >= t0 + p["duration_s"] - p["telemetry_timeout_s"] else
                 ": the estimate stopped (the events say why: an EM that died or restarted, or a NaN filter state,"
                 " which the link does not send: tlm_send_error)"))
    for what, err, tol, unit in (("attitude", att, p["att_tol_deg"], "deg"),
                                 ("rate", rate, p["rate_tol_deg_s"], "deg/s")):
        conv = converged_s(t, np.abs(err) < tol, t0)
        final = f"final error {abs(err[-1]):.3g} {unit}" if err.size else "no estimates"
        ctx.check(f"{what} converged", conv is not None and conv <= p["converge_by_s"],
                  f"below {tol:g} {unit} from {conv:.1f} s, {final} (thesis Fig. 5-6: ~100 s)"
                  if conv is not None else f"never, {final}")
