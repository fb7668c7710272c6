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
    """A procedure parameter that is unknown or not of its type; the message names it."""


@dataclass(frozen=True)
class Param:
    name: str
    default: float | int | bool | str
    unit: str = ""
    help: str = ""

    def parse(self, value: Any) -> float | int | bool | str:
        """`value` (a CLI or dashboard string, or already typed) as this parameter's type."""
        kind = type(self.default)
        if isinstance(value, kind) and not (kind is float and isinstance(value, bool)):
            return value
        text = str(value).strip()
        try:
            if kind is bool:
                if text.lower() not in ("1", "0", "true", "false", "yes", "no", "on", "off"):
                    raise ValueError
                return text.lower() in ("1", "true", "yes", "on")
            return kind(text)
        except ValueError:
            raise ParamError(f"parameter {self.name}: {value!r} is not a {kind.__name__}") from None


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
    COMMON: ClassVar[tuple[Param, ...]] = (
        Param("telemetry_timeout_s", 3.0, "s", "abort if no EM telemetry for this long (6 cycles at 2 Hz)"),
        Param("truth_timeout_s", 1.0, "s", "abort if the truth angle is missing for this long"),
        Param("start_timeout_s", 30.0, "s", "fail if telemetry and truth have not both arrived by then"),
        Param("initial_timeout_s", 60.0, "s", "fail if the EM is not in the initial condition by then"),
    )

    def all_params(self) -> tuple[Param, ...]:
        return self.params + self.COMMON

    def resolve(self, given: dict[str, Any]) -> dict[str, Any]:
        """Defaults overridden by `given`, each parsed to its type; an unknown name is a ParamError."""
        known = {p.name: p for p in self.all_params()}
        unknown = sorted(set(given) - set(known))
        if unknown:
            raise ParamError(f"{self.name}: unknown parameter {unknown[0]!r} (known: {', '.join(known)})")
        return {n: (p.parse(given[n]) if n in given else p.default) for n, p in known.items()}

    def initial(self, p: dict[str, Any]) -> Initial:
        return Initial()

    @abstractmethod
    def run(self, ctx: "ProcedureContext", p: dict[str, Any]) -> None:
        """The steps, commands, waits and checks of one run."""

    def prepare(self, ctx: "ProcedureContext", p: dict[str, Any]) -> None:
        """The common opening of every procedure: wait for the rig, make it safe, confirm the initial condition."""
        ctx.step("connect", "waiting for truth and EM telemetry")
        if not ctx.wait_for(lambda: ctx.truth is not None and ctx.attitude is not None, p["start_timeout_s"],
                            "truth and EM telemetry"):
            ctx.abort("no truth or no EM telemetry: is the testbed up?")
        ctx.step("safe", "control law off, all thrusters off")
        ctx.thrusters_off()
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

