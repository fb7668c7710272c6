"""What a chamber procedure is: named parameters with defaults, the initial condition it needs, and a `run` that
walks through named steps on a ProcedureContext (sessions/runner.py), checking pass/fail criteria as it goes.

A procedure never touches the bus itself: it asks the context to command (ground commands, the lamp), to wait
(testbed time, or a condition with a timeout), and to check. Global aborts (rate beyond the gyro range, telemetry
silent, truth lost, operator abort) are the context's job and apply to every procedure alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any, ClassVar

from bridge.attitude import wrap

if TYPE_CHECKING:
    from sessions.runner import ProcedureContext


class ParamError(ValueError):
    """A procedure parameter that is unknown, not of its type or outside its range; the message names it."""


# Declared ranges shared by many parameters (each Param names its own). Wide enough for any real test, narrow
# enough that a typo (a NaN, a negative duration, 1e308) is refused before the rig moves.
DAY_S = 86400.0
DURATION = (0.0, DAY_S)          # s: how long something is held or observed
TIMEOUT = (1.0, DAY_S)           # s: how long to wait for something
PERIOD = (0.1, 60.0)             # s: how often a command is re-sent
ANGLE = (-360.0, 360.0)          # deg about SBF-Z
SPIN = (-20.0, 20.0)             # deg/s: within the ADIS16251's +-20 deg/s (2.1.3)
ATT_TOL = (0.01, 180.0)          # deg
RATE_TOL = (0.001, 20.0)         # deg/s


@dataclass(frozen=True)
class Param:
    name: str
    default: float | int | bool | str
    unit: str = ""
    help: str = ""
    limits: tuple[float, float] | None = None  # inclusive range of a number; every numeric parameter declares one

    def parse(self, value: Any) -> float | int | bool | str:
        """`value` (a CLI or dashboard string, or already typed) as this parameter's type, within its limits."""
        kind = type(self.default)
        if isinstance(value, bool) and kind is not bool:
            raise ParamError(f"parameter {self.name}: {value!r} is not a {kind.__name__}")
        if isinstance(value, kind) or (kind is float and isinstance(value, int)):
            out = kind(value)
        else:
            text = str(value).strip()
            try:
                if kind is bool:
                    if text.lower() not in ("1", "0", "true", "false", "yes", "no", "on", "off"):
                        raise ValueError
                    out = text.lower() in ("1", "true", "yes", "on")
                else:
                    out = kind(text)
            except (ValueError, OverflowError):
                raise ParamError(f"parameter {self.name}: {value!r} is not a {kind.__name__}") from None
        if self.limits is not None and not self.limits[0] <= out <= self.limits[1]:  # NaN fails this too
            lo, hi = self.limits
            raise ParamError(f"parameter {self.name}: {value!r} is outside {lo:g}..{hi:g}"
                             f"{' ' + self.unit if self.unit else ''}")
        return out


@dataclass(frozen=True)
class Initial:
    """The state a procedure starts from. The embedded simulated testbed is started in it; on a live rig the
    procedure's first step waits (with a timeout) for the operator to bring the EM there."""

    angle_deg: float = 0.0
    rate_deg_s: float = 0.0
    lamp_azimuth_deg: float = 180.0  # face 3 (-X) toward the lamp at angle 0 (5.2.1)


class Procedure(ABC):
    """Base of the six procedures; subclasses set the class attributes and write `run`."""

    name: ClassVar[str]
    summary: ClassVar[str]
    thesis: ClassVar[str]  # where the thesis describes it
    params: ClassVar[tuple[Param, ...]]
    # Fires thrusters: runs only with the thrust interlock's permit, aborted when it closes (bridge/interlock.py).
    needs_thrusters: ClassVar[bool] = False
    COMMON: ClassVar[tuple[Param, ...]] = (
        Param("telemetry_timeout_s", 3.0, "s", "abort if no EM telemetry for this long (6 cycles at 2 Hz)",
              (0.5, 60.0)),
        Param("truth_timeout_s", 1.0, "s", "abort if the truth angle is missing for this long", (0.1, 60.0)),
        Param("start_timeout_s", 30.0, "s", "fail if telemetry and truth have not both arrived by then",
              (1.0, 600.0)),
        Param("initial_timeout_s", 60.0, "s", "fail if the EM is not in the initial condition by then",
              (1.0, 3600.0)),
    )

    def all_params(self) -> tuple[Param, ...]:
        return self.params + self.COMMON

    def resolve(self, given: dict[str, Any]) -> dict[str, Any]:
        """Defaults overridden by `given`, each parsed to its type and checked against its limits; an unknown
        name, a bad value or an inconsistent set (see `problems`) is a ParamError naming it."""
        known = {p.name: p for p in self.all_params()}
        unknown = sorted(set(map(str, given)) - set(known))
        if unknown:
            raise ParamError(f"{self.name}: unknown parameter {unknown[0]!r} (known: {', '.join(known)})")
        try:
            out = {n: (p.parse(given[n]) if n in given else p.default) for n, p in known.items()}
        except ParamError as exc:
            raise ParamError(f"{self.name}: {exc}") from None
        problem = self.problems(out)
        if problem:
            raise ParamError(f"{self.name}: {problem}")
        return out

    def problems(self, p: dict[str, Any]) -> str:
        """What makes this set of (individually valid) parameters inconsistent, or "" (overridden where needed)."""
        return ""

    def initial(self, p: dict[str, Any]) -> Initial:
        return Initial()

    @abstractmethod
    def run(self, ctx: "ProcedureContext", p: dict[str, Any]) -> None:
        """The steps, commands, waits and checks of one run."""

    def prepare(self, ctx: "ProcedureContext", p: dict[str, Any]) -> None:
        """The common opening of every procedure: the interlock's permit (if it fires thrusters), wait for the rig,
        make it safe, confirm the initial condition."""
        if self.needs_thrusters:
            ctx.step("interlock", "waiting for the thrust interlock's permit")
            ctx.require_permit()
        ctx.step("connect", "waiting for truth and EM telemetry")
        if not ctx.wait_for(lambda: ctx.truth is not None and ctx.attitude is not None, p["start_timeout_s"],
                            "truth and EM telemetry"):
            ctx.abort("no truth or no EM telemetry: is the testbed up?")
        ctx.step("safe", "control law off, all thrusters off")
        ctx.thrusters_off("the opening safe step", abort=False)
        ini = self.initial(p)
        ctx.step("initial condition", f"angle {ini.angle_deg:g} deg, rate {ini.rate_deg_s:g} deg/s")

        def there() -> bool:  # a spinning start drifts in angle while the testbed comes up: check its rate only
            return plausible_angle(ctx.angle_deg) and abs(ctx.rate_deg_s - ini.rate_deg_s) < INITIAL_RATE_TOL_DEG_S and (
                ini.rate_deg_s != 0.0 or abs(wrap(ctx.angle_deg - ini.angle_deg, 360.0)) < INITIAL_ANGLE_TOL_DEG)

        ok = ctx.wait_for(there, p["initial_timeout_s"], "the initial condition (operator: set the EM up)")
        angle = ctx.angle_deg
        where = (f"at {wrap(angle, 360.0):.1f} deg" if plausible_angle(angle) else
                 f"absurd angle {angle:.6g} deg (more than {ABSURD_ANGLE_DEG / 360:.0f} turns from the lab zero: "
                 f"a sample of another clock or testbed?)")
        ctx.check("initial condition", ok, f"{where}, {ctx.rate_deg_s:.3f} deg/s")
        if not ok:
            ctx.abort("initial condition not reached")


INITIAL_RATE_TOL_DEG_S = 0.2
INITIAL_ANGLE_TOL_DEG = 5.0
# The truth angle is continuous (multi-turn). 100 turns is more than the EM can make in any session (30 min at the
# 20 deg/s gyro range is 36,000 deg): an angle beyond it is no attitude but a broken or foreign sample.
ABSURD_ANGLE_DEG = 36_000.0


def plausible_angle(angle_deg: float) -> bool:
    """Whether a continuous truth angle can be a real attitude of the EM (finite, within ABSURD_ANGLE_DEG)."""
    return math.isfinite(angle_deg) and abs(angle_deg) <= ABSURD_ANGLE_DEG

