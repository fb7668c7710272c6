"""The virtual EM as a testbed process: its sensors from the bridge, its thrusters to the rig, its telemetry and
commands over the EM link (fsw_link) like the real EM.

What the EM reads from the bridge is what its own hardware would measure: the selected sun sensor and gyro of each
fitted face (bridge/em_model.py) and the magnetometer. Everything else reaches it as the link's sensor injections
(INJ_SUN / INJ_GYRO / INJ_MAG), sent by the testbed for the channels the EM lacks; ground commands come as
CMD_GROUND, the PPU's HV switch as CMD_PPU. It commands the rig's thrusters by publishing ThrusterCommand, and sends
its telemetry records (its PPU's feedback among them, TLM_PPU) at the end of every cycle. Fault injections on a
thruster (`thruster/<i>`: an arc, a weak or failed one) reach its PPU model too, as they reach the rig's, so the PPU
feedback the link decodes shows them. Cycles fall when its own clock (offset, drift) says; in fast mode
``clock.wait_until`` makes the loop lockstep with the rig's truth simulator.
"""
from __future__ import annotations

import logging
import math
import threading
from collections.abc import Mapping
from dataclasses import replace

import can

from bridge import messages as m
from bridge.clock import Clock, SimClock
from bridge.keys import Origin
from bridge.node import Node
from bridge.throttle import EventThrottle
from fsw_link import DictionaryError, Link
from rig.faults import Fault

from .computer import EmComputer

log = logging.getLogger(__name__)
EVENT_EVERY_S = 10.0  # at most one event per kind of bad input in this interval (the counters keep every one)
SENSOR_SETTLE_S = 1.0  # fast mode: longest wall wait for the sensor stream to catch up with the clock


def saturate(link: Link, name: str, values: Mapping[str, float]) -> tuple[dict[str, float], int]:
    """Clip each value to its DBC signal range, as a flight computer saturates a telemetry field; returns the
    values and how many were clipped (a diverging filter must not stop the telemetry)."""
    msg = link.dictionary.db.get_message_by_name(name)
    out = dict(values)
    clipped = 0
    for s in msg.signals:
        v = out.get(s.name)
        if v is None or s.minimum is None or s.maximum is None:
            continue
        c = min(max(v, s.minimum), s.maximum)
        if c != v:
            out[s.name] = c
            clipped += 1
    return out, clipped


class EmProcess:
    """One EmComputer wired to a bridge node and an open link."""

    def __init__(self, computer: EmComputer, node: Node, link: Link, clock: Clock, sensors: Origin = None,
                 faults: tuple[Fault, ...] = ()):
        """``sensors``: None reads the routed (selected) sensor keys, ``"sim"`` the truth simulator's own keys
        (for a testbed without source routing). ``faults``: the rig config's scheduled faults; those on a thruster
        apply to the EM's PPU too, their times counted from the EM's boot (the rig's t = 0 in fast mode)."""
        self.em, self.node, self.link, self.clock = computer, node, link, clock
        self._faults = tuple(f for f in faults if f.thruster_index is not None)
        # Bridge callbacks write the latch while a cycle reads it. In fast mode a cycle also waits until the sensor
        # stream has caught up with the clock: Zenoh delivers each subscription on its own thread, so a reading
        # published before the clock step may still be in flight when the clock wakes the EM. One subscription for
        # all sensor keys keeps the readings in publication order, so one reading stamped at or after the cycle
        # instant means every one sampled before it (all the FSW reads, computer.SensorLatch) has arrived.
        self._cond = threading.Condition()
        self._settle = isinstance(clock, SimClock)
        self._events = EventThrottle(node, EVENT_EVERY_S)
        self._reported: dict[str, int] = {}
        sensor_keys = node.keys.mag(sensors).rsplit("/", 1)[0] + "/**"  # .../sensor/** of the Keys scheme
        node.subscribe(sensor_keys, self._on_sensor)
        node.subscribe(node.keys.fault, self._on_fault, m.FaultInjection)

    def _command_thrusters(self, t: float) -> None:
        self.node.publish(self.node.keys.thruster_cmd, m.ThrusterCommand(t=t, source="sim", levels=self.em.thr_cmd))

    def _on_sensor(self, msg: m.Msg, key: str) -> None:
        if isinstance(msg, m.SunSensor):
            reading = ("sun", msg.face, msg.voltage_mv)
        elif isinstance(msg, m.Gyro):
            reading = ("gyro", msg.face, msg.rate_rad_s)
        elif isinstance(msg, m.Magnetometer):
            reading = ("mag", -1, msg.b_tesla)
        else:
            self._bad_input("em_unexpected_message", f"{type(msg).__name__} on sensor key {key}")
            return
        with self._cond:
            self.em.latch.hardware(*reading, msg.t)
            self._cond.notify_all()

    def _on_fault(self, msg: m.FaultInjection, _key: str) -> None:
        if not msg.target.startswith("thruster/"):
            return  # the EM's sensors are the rig's to break (rig/node.py)
        with self._cond:
            if msg.kind == "clear":
                self.em.clear_faults(msg.target, self.clock.now())
                return
            try:
                self.em.inject_fault(Fault(msg.target, msg.kind, msg.t_start,
                                           math.inf if msg.t_end is None else msg.t_end, msg.value))
            except ValueError as exc:  # the rig refuses it with the reason too
                self._bad_input("em_fault_refused", f"EM: fault {msg.kind} on {msg.target} refused: {exc}")

    def _bad_input(self, kind: str, text: str, n: int = 1) -> None:
        """Count it; publish an event unless one of this kind went out in the last EVENT_EVERY_S."""
        self.node.count(kind, n)
        self._events.event("warning", kind, text)

    def _drain_link(self) -> None:
        try:
            for rec in self.link.records(timeout=0.0):
                self.em.handle(rec.name, rec.values)
        except can.CanError as exc:
            self._bad_input("em_link_receive_error", f"EM link receive failed: {exc}")
        for kind, n in self.em.rejected.items():
            new = n - self._reported.get(kind, 0)
            if new:
                self._reported[kind] = n
                self._bad_input("em_record_rejected", f"EM dropped {new} link record(s) it cannot use: {kind}", new)

    def _report_fsw_events(self) -> None:
        for kind, n in self.em.fsw.events.items():
            key = f"fsw:{kind}"
            new = n - self._reported.get(key, 0)
            if new:
                self._reported[key] = n
                self._bad_input(f"fsw_{kind}", f"FSW {kind.replace('_', ' ')} ({n} so far)", new)

    def step(self, t: float) -> None:
        """One cycle at testbed time ``t``: link input, tsat_gnc, thruster command, telemetry."""
        self._drain_link()
        with self._cond:
            if self._settle and not self._cond.wait_for(lambda: self.em.latch.newest_t >= t - 1e-9, SENSOR_SETTLE_S):
                self._bad_input("sensor_wait_timeouts", f"no sensor reading up to t = {t:.3f} s in fast mode: "
                                                        "the cycle runs on older ones")
            self.em.cycle()
        self._command_thrusters(t)
        self.node.count("fsw_cycles")
        for name, values in self.em.telemetry():
            vals, clipped = saturate(self.link, name, values)
            if clipped:
                self._bad_input("tlm_saturated", f"{name}: {clipped} telemetry value(s) beyond the dictionary range",
                                clipped)
            try:
                self.link.send(name, vals)
            except (can.CanError, DictionaryError) as exc:
                self._bad_input("tlm_send_error", f"{name}: telemetry not sent: {exc}")
            else:
                self.node.sent_extra(self.node.keys.em_link_records)  # fast mode's ledger (bridge/clock.py)
        self._report_fsw_events()
        self.node.counters["ignored_unfitted"] = self.em.latch.ignored_unfitted

    def run(self, stop: threading.Event, duration_s: float | None = None) -> int:
        """Cycle until ``stop`` (or ``duration_s`` of testbed time); returns the number of cycles run."""
        if not self.clock.wait_until(0.0):  # fast mode: block until the clock master publishes testbed time
            return 0
        # Thrusters off at boot, once the bus is up (in fast mode: once every node has joined the clock, so the
        # rig and the recorder hear it, the same in every run).
        self._command_thrusters(self.clock.now())
        if self.em.fsw.time_cntr == 0:
            self.em.boot(self.clock.now())
        t0 = self.clock.now()
        for f in self._faults:
            self.em.inject_fault(replace(f, start_s=t0 + f.start_s, end_s=t0 + f.end_s))
        t_end = None if duration_s is None else self.em.next_cycle_t() + duration_s
        n = 0
        while not stop.is_set():
            t = self.em.next_cycle_t()
            if t_end is not None and t >= t_end:
                break
            if not self.clock.wait_until(t):
                break
            now = self.clock.now()
            if now - t > self.em.param.cyc_period:  # real time only: the machine fell behind a whole cycle
                self._bad_input("loop_overruns", f"FSW cycle due at {t:.3f} ran {now - t:.3f} s late")
            self.step(t)
            n += 1
        return n


def run_em(computer: EmComputer, node: Node, link: Link, clock: Clock, stop: threading.Event,
           duration_s: float | None = None, sensors: Origin = None, faults: tuple[Fault, ...] = ()) -> int:
    """Run the virtual EM over an already-open link (the embedded testbed puts the EM and the link node on one
    python-can virtual bus in one process). Returns the number of FSW cycles run."""
    return EmProcess(computer, node, link, clock, sensors, faults).run(stop, duration_s)
