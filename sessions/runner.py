"""Running one procedure on the bus: the ProcedureContext a procedure's `run` talks to.

The context follows the truth, the EM's telemetry, the gyros, the lamp and the operator's commands, and enforces the
global aborts on every procedure alike. An abort commands the control law off, every thruster of the EM model to 0
and the PPU's HV off at once -- from the callback that saw it (operator abort, over-rate) or from the next tick
(silence) -- as ground commands the FSW executes at its next cycle, so within one control cycle, and repeats them
until the EM's telemetry reads every thruster at 0 (bridge/safing.py); then it records why (a critical
SessionEvent, the final ProcedureStatus). No parameter takes part in an abort: the thrusters and the gyro range are
the EM model's, and the over-rate test is written `not rate <= limit`, so even a NaN limit aborts.

A procedure that fires thrusters (`needs_thrusters`) is one of the thrust interlock's gates (bridge/interlock.py): it
starts only with a fresh permit (its opening step waits at most PERMIT_WAIT_S for one, then refuses, saying why), and
once it has one, an Interlock that closes aborts it from the callback that hears it, and a permit gone stale (the
router or the gauge silent) aborts it at the next tick: both within one control cycle.

Time is testbed time throughout: `wait` goes through the node's clock, so in fast mode the procedure is a lockstep
participant of the sim clock and a 5-minute test takes as long as the machine needs, not 5 minutes.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from typing import Any, Callable

import numpy as np

from bridge import messages as m
from bridge.attitude import attitude_error, quat_z
from bridge.clock import Clock, SimClock
from bridge.em_model import EMConfig
from bridge.interlock import PermitGate
from bridge.node import Node
from sessions.procedures.base import Procedure
from bridge.safing import Safing

log = logging.getLogger(__name__)
TICK_S = 0.1  # the procedure's own cycle: the FSW's 10 Hz design rate, five times the EM's 2 Hz
FINAL = {"pass": "passed", "fail": "failed", "aborted": "aborted"}
SAFE_WAIT_S = 5.0  # testbed s a run waits at its end for the EM to confirm every thruster off (ten 2 Hz cycles)
PERMIT_WAIT_S = 5.0  # testbed s a procedure that fires thrusters waits for the interlock's permit before refusing


def quiet_tick_s() -> float:
    """Fast mode's tick in a plain `wait`: the EM's FSW cycle (the listing's cyc_period, 0.5 s), on its grid.

    In a plain wait a tick only checks the aborts (silence, a stale permit) and repeats the safing commands, and
    whatever it commands the EM reads at its next cycle. A fast-mode tick at the EM's own cycle instant runs first
    (a commander: bridge/clock.py), so the EM reads the same commands at the same cycle as with 10 Hz ticks, while
    the lockstep settles five times less often. Real time keeps TICK_S (its EM cycles are not on the grid)."""
    from rig.em import load_fswparam  # the EM's parameters (a dependency of fast mode only)

    return load_fswparam().cyc_period


def ground_command(node: Node, t: float, command: str, int_arg: int = 0, args: tuple[float, ...] = ()) -> None:
    """Publish one ground command (a name of the link dictionary's enumeration) for execution at once."""
    a = tuple(float(x) for x in args) + (0.0,) * (4 - len(args))
    node.publish(node.keys.em_cmd, m.GroundCommand(t=t, source="sim", t_exec=0.0, command=command, int_arg=int_arg,
                                                   args=a))


class Abort(Exception):
    """Raised inside a procedure's `run` once an abort condition holds; carries the reason."""


class ProcedureContext:
    """One run of one procedure: what it sees, what it may command, how it waits and how it is judged."""

    def __init__(self, node: Node, clock: Clock, procedure: Procedure, params: dict[str, Any],
                 operator: str = "", echo: Callable[[str], None] | None = None, em: EMConfig | None = None,
                 safing: Safing | None = None, gate: PermitGate | None = None) -> None:
        self.node, self.clock, self.procedure, self.p = node, clock, procedure, params
        self.em = em or EMConfig()  # the EM model: its thrusters go off on an abort, its gyro range bounds a run
        self._own_safing = safing is None
        self.safing = safing or Safing(node, clock, self.em)
        self.operator = operator
        self._echo = echo or (lambda line: None)
        self._lock = threading.Lock()
        self.truth: m.TruthAttitude | None = None
        self.attitude: m.EmAttitude | None = None
        self.sensors: m.EmSensors | None = None
        self.lamp_state: m.Lamp | None = None
        self._truth_at = self._tlm_at = (-math.inf, -math.inf)  # last sample: (its testbed time, monotonic arrival)
        self.sun_cycles = [0, 0]  # EM cycles with a valid sun vector, and all cycles
        self.errors: list[tuple[float, float, float]] = []  # (t, attitude error deg, rate error deg/s) per estimate
        self.checks: list[tuple[str, bool, str]] = []
        self.abort_reason: str | None = None
        self.gate = gate
        self._permitted = False  # the run has had its interlock permit: from now on losing it aborts
        self._quiet_tick_s = quiet_tick_s() if isinstance(clock, SimClock) else None
        self.step_name = "start"
        self.t_start = clock.now()
        keys = node.keys
        self._subs = [
            node.subscribe(keys.truth(), self._on_truth, m.TruthAttitude),
            node.subscribe(keys.em_telemetry("*"), self._on_telemetry),
            node.subscribe(keys.gyro("*"), self._on_gyro, m.Gyro),
            node.subscribe(keys.lamp, self._on_lamp, m.Lamp),
            node.subscribe(keys.session("operator"), self._on_operator, m.OperatorCommand),
            node.subscribe(keys.interlock, self._on_interlock, m.Interlock),
        ]
        if self.gate is None:
            self.gate = PermitGate()
            self._subs.append(node.subscribe(keys.interlock, lambda msg, _k: self.gate.update(msg), m.Interlock))

    # --- what the procedure sees --------------------------------------------------------------------------------

    def _on_truth(self, msg: m.TruthAttitude, _key: str) -> None:
        with self._lock:
            self.truth, self._truth_at = msg, (msg.t, time.monotonic())
        if not abs(msg.rate_deg_s) <= self.em.gyro_range_deg_s:  # written so that a NaN limit aborts too
            self.abort(f"rate {msg.rate_deg_s:.2f} deg/s beyond the gyro range +-{self.em.gyro_range_deg_s:g}")

    def _on_telemetry(self, msg: m.Msg, _key: str) -> None:
        with self._lock:
            self._tlm_at = (msg.t, time.monotonic())  # by the sample's testbed time, not its arrival
            if isinstance(msg, m.EmSensors):
                self.sensors = msg
                self.sun_cycles[0] += bool(msg.sun_valid)
                self.sun_cycles[1] += 1
            elif isinstance(msg, m.EmAttitude):
                self.attitude = msg
                if self.truth is not None:
                    err = math.degrees(attitude_error(msg.q_est, self.truth.q))
                    rate = math.degrees(float(np.linalg.norm(np.subtract(msg.w_est, self.truth.w))))
                    self.errors.append((self._tlm_at[0], err, rate))

    def _on_gyro(self, msg: m.Gyro, _key: str) -> None:
        if msg.saturated:
            self.abort(f"gyro on face {msg.face} saturated ({math.degrees(msg.rate_rad_s):.2f} deg/s)")

    def _on_lamp(self, msg: m.Lamp, _key: str) -> None:
        self.lamp_state = msg

    def _on_operator(self, msg: m.OperatorCommand, _key: str) -> None:
        if msg.action == "abort":
            self.abort(f"operator abort{' by ' + msg.operator if msg.operator else ''}"
                       f"{': ' + str(msg.args['reason']) if msg.args.get('reason') else ''}")

    def _on_interlock(self, msg: m.Interlock, _key: str) -> None:
        if self._permitted and not msg.permit and self.step_name != "done":  # done: already made safe
            self.abort(f"interlock closed: {msg.reason}")

    def require_permit(self) -> None:
        """Wait (at most PERMIT_WAIT_S) for a fresh interlock permit; without one, refuse to go on, saying why."""
        if not self.wait_for(lambda: self.gate.open(self.now()), PERMIT_WAIT_S, "the thrust interlock's permit"):
            self.abort(f"refused to start: {self.gate.closed_because(self.now())}")
            self._raise_if_aborted()
        self._permitted = True
        last = self.gate.last
        self.note(f"interlock permits: {last.reason if last else ''}")

    def now(self) -> float:
        return self.clock.now()

    @property
    def angle_deg(self) -> float:
        """The true angle about SBF-Z (continuous, multi-turn)."""
        return self.truth.angle_deg if self.truth else math.nan

    @property
    def rate_deg_s(self) -> float:
        return self.truth.rate_deg_s if self.truth else math.nan

    def error_series(self, since: float = -math.inf) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t, attitude error deg, rate error deg/s) of the estimates received since testbed time `since`."""
        with self._lock:
            rows = [r for r in self.errors if r[0] >= since]
        a = np.array(rows, float).reshape(-1, 3)
        return a[:, 0], a[:, 1], a[:, 2]

    # --- steps, commands, waits, checks -------------------------------------------------------------------------

    def status(self, state: str, verdict: str | None = None, detail: str = "") -> None:
        self.node.publish(self.node.keys.session("procedure"), m.ProcedureStatus(
            t=self.now(), source="sim", procedure=self.procedure.name, step=self.step_name, state=state,
            verdict=verdict, params=self.p, detail=detail))

    def step(self, name: str, detail: str = "") -> None:
        """Enter the named step: announced on the bus, in the log and on the console."""
        self._raise_if_aborted()
        self.step_name = name
        self._echo(f"[{self.now() - self.t_start:8.1f} s] step {name}{': ' + detail if detail else ''}")
        self.status("running", detail=detail)
        self.node.event("info", "procedure_step", f"{self.procedure.name}: {name} {detail}".strip(), step=name)

    def command(self, command: str, int_arg: int = 0, args: tuple[float, ...] = ()) -> None:
        """A ground command the FSW executes at its next cycle (t_exec 0: at once)."""
        if self.abort_reason is None:  # the run takes the EM over from its opening safing; an abort never yields
            self.safing.handed_over()
        ground_command(self.node, self.now(), command, int_arg, args)

    def attitude_command(self, angle_deg: float, rate_deg_s: float = 0.0) -> None:
        """Command the attitude `angle_deg` about SBF-Z and the body rate `rate_deg_s` about it."""
        self.command("ATT_QUAT", args=quat_z(math.radians(angle_deg)))
        self.command("BODY_RATES", args=(0.0, 0.0, math.radians(rate_deg_s)))

    def lamp(self, **fields: Any) -> None:
        self.node.publish(self.node.keys.lamp_cmd, m.LampCommand(t=self.now(), source="sim", **fields))

    def thrusters_off(self, why: str = "making the rig safe", abort: bool = True, hv_off: bool | None = None) -> None:
        """Control law off, every thruster of the EM model to 0 (and the HV off: by default on an abort),
        repeated until the EM's telemetry confirms it (or, for the opening's `abort=False`, until the procedure
        commands the EM itself)."""
        self.safing.command_off(f"{self.procedure.name}: {why}", abort, hv_off)

    def wait(self, seconds: float) -> None:
        """Let `seconds` of testbed time pass (aborts still apply)."""
        end = self.now() + seconds
        while (now := self.now()) < end - 1e-9:
            c = self._quiet_tick_s
            self._tick(min(TICK_S if c is None else (math.floor(now / c + 1e-6) + 1) * c - now, end - now))

    def wait_for(self, condition: Callable[[], bool], timeout_s: float, what: str) -> bool:
        """Wait until `condition()` holds, at most `timeout_s` of testbed time; False (and logged) on timeout."""
        end = self.now() + timeout_s
        while not condition():
            if self.now() >= end:
                self._echo(f"[{self.now() - self.t_start:8.1f} s]   timed out after {timeout_s:g} s: {what}")
                return False
            self._tick(TICK_S)
        return True

    def note(self, text: str) -> None:
        """A finding that is not a criterion (reported with the run)."""
        self._echo(f"[{self.now() - self.t_start:8.1f} s]   note: {text}")
        self.node.event("info", "procedure_note", f"{self.procedure.name}: {text}")

    def check(self, name: str, passed: bool, detail: str) -> bool:
        """Record one pass/fail criterion."""
        self.checks.append((name, bool(passed), detail))
        line = f"{'PASS' if passed else 'FAIL'} {name}: {detail}"
        self._echo(f"[{self.now() - self.t_start:8.1f} s]   {line}")
        self.status("running", detail=line)  # the dashboard and `hil run` show criteria as they are judged
        self.node.event("info" if passed else "warning", "procedure_check",
                        f"{self.procedure.name}: {name} {'passed' if passed else 'failed'}: {detail}",
                        check=name, passed=bool(passed))
        return passed

    # --- aborts -------------------------------------------------------------------------------------------------

    def abort(self, reason: str) -> None:
        """Abort the run: thrusters off now, reason recorded; the procedure stops at its next wait."""
        with self._lock:
            if self.abort_reason is not None:
                return
            self.abort_reason, step = reason, self.step_name
        self.thrusters_off(f"abort: {reason}")
        self._echo(f"[{self.now() - self.t_start:8.1f} s] ABORT in step {step}: {reason}")
        self.node.event("critical", "procedure_aborted", f"{self.procedure.name} aborted in step "
                        f"{step}: {reason}; all thrusters commanded off", reason=reason, step=step)

    def _tick(self, dt: float) -> None:
        if not self.clock.wait_until(self.now() + dt):
            self.abort("the testbed clock stopped")
        self.safing.tick()
        now = self._arrival()
        with self._lock:
            truth_at, tlm_at = self._truth_at, self._tlm_at
        if self._silent(truth_at, now, self.p["truth_timeout_s"]):
            self.abort(f"truth lost: no truth angle for {now[0] - truth_at[0]:.1f} s")
        elif self._silent(tlm_at, now, self.p["telemetry_timeout_s"]):
            self.abort(f"telemetry silent for {now[0] - tlm_at[0]:.1f} s")
        elif self._permitted and (why := self.gate.closed_because(now[0])):
            self.abort(why)
        elif now[0] - self.t_start > self.p["start_timeout_s"] and -math.inf in (truth_at[0], tlm_at[0]):
            self.abort(f"no {'truth' if truth_at[0] == -math.inf else 'EM telemetry'} after "
                       f"{self.p['start_timeout_s']:g} s")
        self._raise_if_aborted()

    def _arrival(self) -> tuple[float, float]:
        return self.clock.now(), time.monotonic()

    @staticmethod
    def _silent(last: tuple[float, float], now: tuple[float, float], timeout_s: float) -> bool:
        """Silent for `timeout_s` of testbed time and of wall time alike, once heard at all. In real time the two
        are one; in fast mode a relay that is no clock participant (the source router) may lag the clock by a
        second of testbed time in a few milliseconds, which is no loss of truth."""
        return last[0] > -math.inf and now[0] - last[0] > timeout_s and now[1] - last[1] > timeout_s

    def _raise_if_aborted(self) -> None:
        if self.abort_reason is not None:
            raise Abort(self.abort_reason)

    # --- the whole run ------------------------------------------------------------------------------------------

    def execute(self) -> str:
        """Run the procedure to its verdict: pass, fail or aborted (a bug in the procedure aborts it too)."""
        self._echo(f"procedure {self.procedure.name} ({self.procedure.summary})")
        self.status("running", detail="started")
        detail = ""
        try:
            self.procedure.run(self, self.p)
            verdict = "pass" if self.checks and all(ok for _, ok, _ in self.checks) else "fail"
            failed = [n for n, ok, _ in self.checks if not ok]
            detail = f"failed: {', '.join(failed)}" if failed else f"{len(self.checks)} check(s) passed"
        except Abort as exc:
            verdict, detail = "aborted", str(exc)
        except Exception as exc:  # a bug in a procedure: thrusters off, and say so, never leave the rig firing
            log.exception("procedure %s failed", self.procedure.name)
            self.abort(f"procedure error: {exc!r}")
            verdict, detail = "aborted", self.abort_reason or repr(exc)
        self.step_name = "done"
        # every run ends with the rig safe, whatever it left commanded; an aborted one with the HV off as well
        self.thrusters_off(f"run ended ({verdict})", hv_off=self.abort_reason is not None)
        if not self._await_safe():
            detail += "; thrusters NOT confirmed off (still being commanded off)"
        self.status(FINAL[verdict], verdict=verdict, detail=detail)
        self.node.event("info" if verdict == "pass" else "warning", "procedure_verdict",
                        f"{self.procedure.name}: {verdict} ({detail})", verdict=verdict,
                        checks={n: ok for n, ok, _ in self.checks})
        self._echo(f"verdict: {verdict} ({detail})")
        return verdict

    def _await_safe(self) -> bool:
        """Wait (at most SAFE_WAIT_S of testbed time) until the EM confirms every thruster off."""
        end = self.now() + SAFE_WAIT_S
        while not self.safing.confirmed.is_set() and self.now() < end:
            if not self.clock.wait_until(self.now() + TICK_S):
                break
            self.safing.tick()
        return self.safing.confirmed.is_set()

    def close(self) -> None:
        for sub in self._subs:
            self.node.unsubscribe(sub)
        if self._own_safing:
            self.safing.close()
