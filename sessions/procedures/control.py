"""What the four attitude-control procedures (Table 6.1) share: closing the loop, settling on a target, holding."""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from bridge.attitude import wrap


def close_loop(ctx, angle_deg: float, rate_deg_s: float) -> None:
    """Command attitude and rate, then turn the control law on (estimator on first: control flies the estimate)."""
    ctx.step("command", f"attitude {angle_deg:g} deg, rate {rate_deg_s:g} deg/s, control law on")
    ctx.command("ESTIMATOR", 1)
    ctx.attitude_command(angle_deg, rate_deg_s)
    ctx.command("CONTROL", 1)


def hold(ctx, seconds: float, error_deg: Callable[[], float], rate_err_deg_s: Callable[[], float],
         every_s: float = 0.5, each: Callable[[], None] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Sample the angle and rate errors every `every_s` for `seconds` (calling `each` first, e.g. to re-command);
    returns both series."""
    angle, rate = [], []
    end = ctx.now() + seconds
    while ctx.now() < end - 1e-9:
        if each is not None:
            each()
        ctx.wait(min(every_s, end - ctx.now()))
        angle.append(error_deg())
        rate.append(rate_err_deg_s())
    return np.array(angle), np.array(rate)


def angle_error(ctx, target_deg: Callable[[], float] | float) -> Callable[[], float]:
    """The true angle's error from a (possibly moving) target, wrapped to +-180 deg."""
    target = target_deg if callable(target_deg) else (lambda: target_deg)
    return lambda: wrap(ctx.angle_deg - target(), 360.0)


def settle_and_hold(ctx, p: dict[str, Any], target_deg: float, t0: float) -> None:
    """Wait (at most `settle_timeout_s`) until the EM is at rest on `target_deg`, then hold it `hold_s`; checks
    "settled" (with the time since `t0`) and "held on target" (`att_tol_deg`, `rate_tol_deg_s`)."""
    err = angle_error(ctx, target_deg)
    ctx.step("settle", f"|angle error| < {p['att_tol_deg']:g} deg and |rate| < {p['rate_tol_deg_s']:g} deg/s")
    settled = ctx.wait_for(lambda: abs(err()) < p["att_tol_deg"] and abs(ctx.rate_deg_s) < p["rate_tol_deg_s"],
                           p["settle_timeout_s"], "settled on target")
    ctx.check("settled", settled, f"after {ctx.now() - t0:.1f} s, error {err():.2f} deg, "
                                  f"rate {ctx.rate_deg_s:.3f} deg/s")
    ctx.step("hold", f"{p['hold_s']:g} s on target")
    errors, _ = hold(ctx, p["hold_s"], err, lambda: ctx.rate_deg_s)
    worst = float(abs(errors).max()) if errors.size else float("nan")
    ctx.check("held on target", worst < p["att_tol_deg"], f"max |error| {worst:.2f} deg")


def track(ctx, target_deg: Callable[[], float], rate_deg_s: float, until: Callable[[], bool], timeout_s: float,
          period_s: float) -> bool:
    """Re-command the attitude `target_deg()` (with body rate `rate_deg_s`) every `period_s` until `until()` holds;
    False if `timeout_s` passes first. Ground guidance for a moving target, which the FSW's table cannot express."""
    end = ctx.now() + timeout_s
    while not until():
        if ctx.now() >= end:
            return False
        ctx.attitude_command(target_deg(), rate_deg_s)
        ctx.wait(period_s)
    return True
