"""Making the EM safe, unconditionally: control law off, every thruster of the EM model to 0 and, on an abort, the
PPU's high voltage off; and again until the EM's own telemetry reads every thruster at 0 and the PPU's reads every
channel's HV off.

Why repeat: a ground command can be lost on the link or arrive while the FSW is mid-cycle, and with the control law
off the FSW holds the last levels it was given, so one lost THRUSTLEVEL leaves a thruster firing. Why "every
thruster of the model": no procedure parameter decides how many there are. The count is the EM model's
(bridge.em_model.EMConfig.n_thrusters) or, if the telemetry reports more (a rig built otherwise), that many.
Why HV off only on an abort: a procedure's opening safing and the end of a run that was not aborted leave the PPU
as it was, so the next procedure can fire; an aborted run leaves it off until an operator switches it on again
(PpuCommand). The HV is confirmed off by the routed PPU telemetry (actuator/ppu); a testbed whose PPU has never
reported (no PPU telemetry heard at all) is confirmed by the thrusters alone, and the event says so.

In the base because two nodes make the EM safe: the session manager on every abort, and the supervisor when the
session manager itself ends mid-procedure (bridge/testbed_cli.py), an abort nobody else would make.
"""

from __future__ import annotations

import math
import threading

from bridge import messages as m
from bridge.clock import Clock
from bridge.em_model import EMConfig
from bridge.node import Node

RESEND_S = 1.0  # testbed s: two cycles of the EM's 2 Hz FSW, so a reading this old after a send means it was missed
NAG_S = 10.0  # how often an unconfirmed safing says so (critical) while it keeps trying


def command_off(node: Node, t: float, thrusters: int, hv_off: bool) -> None:
    """Control law off, then every thruster to level 0 (ground commands executed at the FSW's next cycle), and the
    PPU's HV off if `hv_off` (the rig's PPU model and, through the link, the EM's obey it)."""
    for command, int_arg in (("CONTROL", 0), *(("THRUSTLEVEL", i) for i in range(thrusters))):
        node.publish(node.keys.em_cmd, m.GroundCommand(t=t, source="sim", t_exec=0.0, command=command,
                                                       int_arg=int_arg))
    if hv_off:
        node.publish(node.keys.ppu_cmd, m.PpuCommand(t=t, source="sim", hv_on=False, operator="safing"))


class Safing:
    """Commands the EM safe and keeps at it until its telemetry (em/telemetry/control) reads every thruster at 0."""

    def __init__(self, node: Node, clock: Clock, model: EMConfig | None = None) -> None:
        self.node, self.clock = node, clock
        self.model_thrusters = (model or EMConfig()).n_thrusters
        self.reported_thrusters = 0
        self.confirmed = threading.Event()
        self.confirmed.set()
        self._lock = threading.Lock()
        self._reason = ""
        self._abort = self._hv_off = False
        self._thrusters_safe = self._hv_safe = False
        self._ppu_heard = False
        self._sent_at = self._nagged_at = -math.inf
        self._sends = 0
        self._subs = [node.subscribe(node.keys.em_telemetry("control"), self._on_control, m.EmControl),
                      node.subscribe(node.keys.thrusters, self._on_state, m.ThrusterState),
                      node.subscribe(node.keys.ppu(), self._on_ppu, m.PpuTelemetry)]

    @property
    def thrusters(self) -> int:
        return max(self.model_thrusters, self.reported_thrusters)

    def command_off(self, reason: str, abort: bool = True, hv_off: bool | None = None) -> None:
        """Control law off and every thruster to 0 now, and HV off if `hv_off` (default: on an abort), then until
        confirmed (see module doc). Only a procedure's own opening safing (`abort` False) may be handed over to
        the procedure before it is confirmed."""
        with self._lock:
            self._reason, self._sends, self._abort = reason, 0, abort
            self._hv_off = abort if hv_off is None else hv_off
            self._thrusters_safe, self._hv_safe = False, not self._hv_off
            self.confirmed.clear()
            self._send()

    def _send(self) -> None:  # with the lock held
        self._sent_at = self.clock.now()
        self._sends += 1
        self.node.count("safing_commands")
        command_off(self.node, self._sent_at, self.thrusters, self._hv_off)

    def _confirm_if_safe(self) -> None:  # with the lock held
        if not self._thrusters_safe or not (self._hv_safe or not self._ppu_heard):
            return
        self.confirmed.set()
        hv = ("" if not self._hv_off else ", PPU telemetry reads HV off" if self._hv_safe
              else ", no PPU telemetry heard to confirm HV off")
        self.node.event("info", "thrusters_safe", f"EM telemetry reads all thrusters at 0{hv} ({self._reason}; "
                        f"{self._sends} command set(s) sent)", reason=self._reason, sends=self._sends,
                        hv_off=self._hv_off and self._hv_safe)

    def _on_ppu(self, msg: m.PpuTelemetry, _key: str) -> None:
        with self._lock:
            self._ppu_heard = True
            if self.confirmed.is_set() or msg.t < self._sent_at or not self._hv_off:
                return
            if not any(msg.hv_enabled):
                self._hv_safe = True
                self._confirm_if_safe()
            elif msg.t - self._sent_at >= RESEND_S:
                self.node.count("safing_repeats")
                self._send()

    def _seen_firing(self, levels: list[float]) -> None:
        """A thruster reported firing exists, whatever the model says (the link pads the FSW's array to 8)."""
        firing = [i for i, level in enumerate(levels) if level]
        if firing:
            self.reported_thrusters = max(self.reported_thrusters, firing[-1] + 1)

    def _on_state(self, msg: m.ThrusterState, _key: str) -> None:
        self._seen_firing(msg.commanded)

    def _on_control(self, msg: m.EmControl, _key: str) -> None:
        self._seen_firing(msg.thruster_cmd)
        with self._lock:
            if self.confirmed.is_set() or msg.t < self._sent_at:
                return
            if not any(msg.thruster_cmd):
                self._thrusters_safe = True
                self._confirm_if_safe()
            elif msg.t - self._sent_at >= RESEND_S:
                self.node.count("safing_repeats")
                self._send()

    def handed_over(self) -> None:
        """A running procedure (not aborted) commands the EM again after making it safe: stop re-sending, or the
        repeats would switch its control law off under it."""
        with self._lock:
            if not self._abort:
                self.confirmed.set()

    def tick(self) -> None:
        """Called every procedure tick: re-send while the EM is silent, and say so now and then."""
        with self._lock:
            if self.confirmed.is_set():
                return
            now = self.clock.now()
            if now - self._sent_at >= RESEND_S:
                self.node.count("safing_repeats")
                self._send()
            if now - self._nagged_at >= NAG_S:
                self._nagged_at = now
                if self._sends > 2:
                    self.node.event("critical", "thrusters_unconfirmed",
                                    f"thrusters{' and HV' if self._hv_off else ''} not yet confirmed off "
                                    f"({self._reason}): {self._sends} command sets sent, EM telemetry still reads "
                                    f"a thruster on{', HV on' if self._hv_off else ''} or is silent",
                                    reason=self._reason)

    def close(self) -> None:
        for sub in self._subs:
            self.node.unsubscribe(sub)
