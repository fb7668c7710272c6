"""The thrust interlock, once: whether thrust may leave the testbed, decided by one authority, enforced at every gate.

Why it exists: the electrospray thrusters run only in vacuum (thesis 5.1.4); fired at a poor vacuum their +-1600 V
emitters arc (2.2.3). So no thruster level above 0 and no PPU high voltage leaves the testbed unless the chamber
pressure is fresh and below `limit_pa`, or an operator has overridden the interlock by name, with a reason, for a
bounded time.

- The authority (`InterlockAuthority`) is hosted by the source router, the one node every testbed runs that already
  sees the chamber pressure (it routes the `chamber` channel like a sensor). On every pressure sample it judges and
  publishes an `Interlock` on `chamber/interlock`, stamped with the sample's testbed time, so in fast mode the
  verdicts are the same in every run. Only the pressure of the trusted origin counts: the simulation's only when the
  channel's mode is `sim` (the all-simulated testbed); otherwise the gauge's, so a dead gauge never lets the routing's
  fallback to the (pumped-down) simulated chamber open the interlock.
- A gate (`PermitGate`) sits wherever thrust can leave the testbed: the rig's simulated thrusters, the EM link
  (thrust-making ground commands, HV on), the session manager (procedures that need thrusters). A gate that has not
  heard a permit stamped within `fresh_s` of its own clock is closed, so a dead router, a lost bus or a silent gauge
  close every gate without anyone having to say so (fail safe).
- Override: only `OperatorCommand(action="interlock_override", args={"reason", "duration_s"}, operator=WHO)`; it
  holds for `duration_s` (at most `override_max_s`) or until `interlock_override_clear`. Each is a critical
  `SessionEvent(kind="interlock")` naming who, so it is in the recording; a malformed one is refused and counted.
"""

from __future__ import annotations

import argparse
import math
import threading
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

from bridge import messages as m
from bridge.commands import within

if TYPE_CHECKING:
    from bridge.node import Node

OVERRIDE = "interlock_override"
OVERRIDE_CLEAR = "interlock_override_clear"
REASON_MAX = 500


@dataclass(frozen=True)
class InterlockConfig:
    """`limit_pa`: the pressure at and above which nothing may fire. Choice (the thesis gives none): 1e-2 Pa
    (1e-4 mbar), an order of magnitude under where ionic-liquid electrosprays start to arc and two above the
    simulated chamber's ultimate pressure. `fresh_s`: a pressure sample, and a permit, older than this counts as none
    (two EM cycles at 2 Hz; ten samples of a 10 Hz gauge). `override_max_s`: the longest an override may be asked
    for."""

    limit_pa: float = 1.0e-2
    fresh_s: float = 1.0
    override_max_s: float = 3600.0

    def __post_init__(self) -> None:
        lo, hi = m.bounds(m.Interlock, "limit_pa")
        if not (isinstance(self.limit_pa, (int, float)) and lo < self.limit_pa <= hi):  # NaN fails too
            raise ValueError(f"interlock limit_pa must be in ({lo:g}, {hi:g}] Pa, got {self.limit_pa!r}")
        if not (isinstance(self.fresh_s, (int, float)) and 0.0 < self.fresh_s <= 60.0):
            raise ValueError(f"interlock fresh_s must be in (0, 60] s, got {self.fresh_s!r}")
        if not (isinstance(self.override_max_s, (int, float)) and 0.0 < self.override_max_s <= 86400.0):
            raise ValueError(f"interlock override_max_s must be in (0, 86400] s, got {self.override_max_s!r}")

    def to_args(self) -> list[str]:
        return ["--limit-pa", repr(self.limit_pa), "--fresh-s", repr(self.fresh_s)]

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> "InterlockConfig":
        """From `add_arguments`' options (a gate's, without --limit-pa, keeps the default limit it never applies)."""
        return cls(limit_pa=getattr(args, "limit_pa", cls.limit_pa), fresh_s=args.fresh_s)


def add_arguments(parser: argparse.ArgumentParser, judge: bool = True) -> None:
    """The interlock's options (the testbed passes its [chamber] values): the authority's limit (`judge`) and the
    freshness every gate applies."""
    d = InterlockConfig()
    if judge:
        parser.add_argument("--limit-pa", type=within(0.0, m.bounds(m.Interlock, "limit_pa")[1], "Pa"),
                            default=d.limit_pa, metavar="PA",
                            help=f"interlock: thrust only below this chamber pressure (default {d.limit_pa:g} Pa)")
    parser.add_argument("--fresh-s", type=within(0.0, 60.0, "s"), default=d.fresh_s, metavar="S",
                        help=f"interlock: a pressure or permit older than this is none (default {d.fresh_s:g} s)")


def thrust_refusal(msg: m.Msg) -> str:
    """Why `msg` would make thrust ('' if it would not): a THRUSTLEVEL above 0, the control law on, HV on."""
    if isinstance(msg, m.GroundCommand):
        if msg.command == "THRUSTLEVEL" and not msg.args[0] <= 0.0:
            return f"THRUSTLEVEL {msg.args[0]:g} for thruster {msg.int_arg}"
        if msg.command == "CONTROL" and msg.int_arg != 0:
            return "CONTROL on"
    if isinstance(msg, m.PpuCommand) and msg.hv_on:
        return "HV on"
    return ""


class PermitGate:
    """A gate's view of the interlock: open only while the last Interlock heard was a permit stamped within
    `fresh_s` of `now`. `listen` subscribes to the node's interlock key (`on_change`: called when a verdict turns
    from the one before); `update` is for a caller that orders the messages itself (the fast-mode rig)."""

    def __init__(self, fresh_s: float = InterlockConfig.fresh_s) -> None:
        self.fresh_s = fresh_s
        self.last: m.Interlock | None = None
        self._lock = threading.Lock()

    def listen(self, node: Node, on_change: Callable[[m.Interlock], None] | None = None) -> "PermitGate":
        def handle(msg: m.Interlock, _key: str) -> None:
            before = self.last
            self.update(msg)
            if on_change is not None and before is not None and before.permit != msg.permit:
                on_change(msg)
        node.subscribe(node.keys.interlock, handle, m.Interlock)
        return self

    def update(self, msg: m.Interlock) -> None:
        with self._lock:
            if self.last is None or msg.t >= self.last.t:
                self.last = msg

    def closed_because(self, now: float) -> str:
        """'' while the gate is open at testbed time `now`, else why it is closed."""
        with self._lock:
            last = self.last
        if last is None:
            return "no interlock permit heard (is the router up?)"
        if not last.permit:
            return f"interlock closed: {last.reason}"
        age = now - last.t
        if not age <= self.fresh_s:
            return f"interlock permit lost: the last is {age:.2f} s old (fresh within {self.fresh_s:g} s)"
        return ""

    def open(self, now: float) -> bool:
        return not self.closed_because(now)


@dataclass
class _Override:
    operator: str
    reason: str
    until: float


class InterlockAuthority:
    """Judges each chamber pressure sample and publishes the Interlock; takes the operator's overrides.

    `trusted()` names the origin whose pressure counts (`sim` or `hw`, see the module docstring); the router calls
    `on_pressure` with every chamber sample of either origin, good or bad."""

    def __init__(self, node: Node, config: InterlockConfig, trusted: Callable[[], str]) -> None:
        self.node, self.config, self._trusted = node, config, trusted
        self._lock = threading.Lock()
        self._last: m.ChamberPressure | None = None
        self._override: _Override | None = None
        self._permit: bool | None = None
        self.judged_at = -math.inf
        node.subscribe(node.keys.session("operator"), self._on_operator, m.OperatorCommand)

    def on_pressure(self, origin: str, msg: m.ChamberPressure) -> None:
        with self._lock:
            if origin == self._trusted() and (self._last is None or msg.t >= self._last.t):
                self._last = msg
        self.evaluate(msg.t)

    def judge(self, now: float) -> tuple[bool, str]:
        """(permit, why) at testbed time `now`."""
        with self._lock:
            last, ovr = self._last, self._override
        cfg, origin = self.config, self._trusted()
        if ovr is not None and now < ovr.until:
            return True, f"OVERRIDE by {ovr.operator} for {ovr.until - now:.0f} s more: {ovr.reason}"
        if last is None:
            return False, f"no chamber pressure from the {'simulation' if origin == 'sim' else 'gauge'} yet"
        age = now - last.t
        if not age <= cfg.fresh_s:
            return False, f"chamber pressure silent: the last reading of {last.gauge} is {age:.1f} s old"
        if last.status != "ok" or last.pressure_pa is None:
            return False, f"gauge {last.gauge} gives no reading ({last.status})"
        if not last.pressure_pa < cfg.limit_pa:
            return False, f"chamber pressure {last.pressure_pa:.3g} Pa at or above the limit {cfg.limit_pa:.3g} Pa"
        return True, f"chamber pressure {last.pressure_pa:.3g} Pa below the limit {cfg.limit_pa:.3g} Pa"

    def evaluate(self, now: float) -> m.Interlock:
        """Judge at `now`, publish the verdict, and record a change of verdict (or an override's end) as an event."""
        permit, reason = self.judge(now)
        with self._lock:
            last, ovr = self._last, self._override
            if ovr is not None and now >= ovr.until:
                self._override = None
            before, self._permit = self._permit, permit
            changed = permit != before
            self.judged_at = now
        active = ovr is not None and now < ovr.until
        fresh = last is not None and now - last.t <= self.config.fresh_s and last.status == "ok"
        pressure = last.pressure_pa if fresh else None  # a stale reading is no pressure
        msg = m.Interlock(t=now, source=self._trusted(), permit=permit, reason=reason,  # type: ignore[arg-type]
                          limit_pa=self.config.limit_pa, pressure_pa=pressure, override=active,
                          override_by=ovr.operator if active else "")
        if ovr is not None and not active:
            self.node.event("warning", "interlock", f"interlock override by {ovr.operator} ended",
                            operator=ovr.operator, override=False)
        if changed:
            self.node.count("interlock_changes")
            # critical when a permit is lost; a testbed that starts closed (nothing heard yet, vented) only warns
            self.node.event("info" if permit else "critical" if before else "warning", "interlock",
                            f"interlock {'PERMITS' if permit else 'CLOSED'}: {reason}", permit=permit, reason=reason,
                            t=now)
        self.node.publish(self.node.keys.interlock, msg)
        return msg

    def _on_operator(self, cmd: m.OperatorCommand, _key: str) -> None:
        if cmd.action not in (OVERRIDE, OVERRIDE_CLEAR):
            return
        now = self.node.now()
        who = cmd.operator.strip()
        if cmd.action == OVERRIDE_CLEAR:
            with self._lock:
                ovr, self._override = self._override, None
            self.node.event("warning", "interlock", f"interlock override cleared by {who or '?'}"
                            + (f" (it was {ovr.operator}'s)" if ovr else " (none was in force)"),
                            operator=who, override=False)
            self.evaluate(now)
            return
        reason, duration = cmd.args.get("reason"), cmd.args.get("duration_s")
        problem = ("no operator named (OperatorCommand.operator)" if not who else
                   "args.reason must be a non-empty text" if not (isinstance(reason, str) and reason.strip()) else
                   f"args.reason is longer than {REASON_MAX} characters" if len(reason) > REASON_MAX else
                   f"args.duration_s must be a number in (0, {self.config.override_max_s:g}] s, got {duration!r:.40}"
                   if isinstance(duration, bool) or not isinstance(duration, (int, float))
                   or not 0.0 < duration <= self.config.override_max_s else "")
        if problem:
            self.node.count("interlock_overrides_refused")
            self.node.event("error", "interlock", f"interlock override by {who or '?'} refused: {problem}",
                            operator=who, override=False, refused=problem)
            return
        with self._lock:
            self._override = _Override(who, reason.strip(), now + float(duration))
        self.node.count("interlock_overrides")
        self.node.event("critical", "interlock", f"interlock OVERRIDDEN by {who} for {float(duration):g} s: "
                        f"{reason.strip()}", operator=who, override=True, reason=reason.strip(),
                        duration_s=float(duration))
        self.evaluate(now)
