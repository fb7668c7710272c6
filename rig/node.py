"""The rig node: TruthSim on the bus.

Publishes (all ``source="sim"``, on the ``sim/`` keys that the bridge's source routing reads): truth attitude, every
simulated sensor on all six faces (the EM's missing ones too), and on the plain keys the thruster state, the lamp,
synthetic camera frames (when the config has a ``[camera]`` table), the simulated chamber's gauge reading on
``sim/chamber/pressure`` and fault start/end as SessionEvents; the PPU model's telemetry on ``sim/actuator/ppu``.
Subscribes to thruster commands, the PPU's HV command, lamp commands and fault injections; a bad one is counted and
reported, never raised.

The thrust interlock's gate (bridge/interlock.py): no simulated thruster runs above 0, and no HV-on command is taken,
without a fresh permit on ``chamber/interlock``; while the gate is closed every command is held at 0 before each
step is integrated. In fast mode a permit counts from the instant the clock has settled past its stamp
(``SimClockMaster.settled_t``), when it has certainly arrived, so the step at which the gate acts is the same in
every run.

Emulating the EM's hardware (``emulate_em=True``, the embedded testbed, where the virtual EM has no sensors of its
own): for the faces the EM has fitted, the rig also publishes on the ``hw/`` keys what those physical sensors read,
with every injected fault, and a dead one publishes nothing; the ``sim/`` keys then carry the fault-free model the
routing falls back to. A fault on a channel without hardware (an unfitted face, the fed field) hits the ``sim/`` value.

Real time: steps are paced by bridge.clock.WallClock; testbed time is Unix time, ``t0 + k dt``. A step that ends
after its slot is a missed deadline (counted as ``loop_overruns``); the sim then catches up without sleeping.
Fast mode: the rig is the clock master (bridge.clock.SimClockMaster). It first waits for every participant and
forwarding member to be up, so nothing it publishes goes unheard. Each step publishes the state at t_k, then
advances the clock to t_k once every participant has asked for t_k or later and (when one is about to run) every
node has handled what was sent before; only then are the commands stamped before t_k applied and the body
integrated to t_k+1. A command stamped t_k therefore acts
from t_k+1 (one step, 10 ms, of actuation delay), in real time and fast mode alike, and a fast run is the same for
the same seed however the machine is loaded.
"""
from __future__ import annotations

import logging
import math
import os
import pickle
import queue
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from bridge import messages as m
from bridge.clock import EPS, SimClockMaster, WallClock
from bridge.interlock import InterlockConfig, PermitGate
from bridge.node import Node
from rig import bus_messages
from rig.config import RigConfig
from rig.faults import Fault, Reading
from rig.sensors import SensorReading
from rig.truth import Tick, TruthSim

log = logging.getLogger(__name__)
# Zenoh may deliver the first put of a just-declared publisher after later puts of older ones; Node declares a
# publisher on its first publish. So in fast mode the rig lets its t = 0 messages (one per key) settle before it
# first advances the clock, or a follower could wake at t = 0 without them.
_FIRST_PUT_SETTLE_S = 0.2
# Fast mode: the longest span of steps in one batch. The EM's 0.5 s cycle, so the steps between two control instants
# go out as one put: each put wakes every node, and one put a cycle ran ~10 % faster than one every 0.1 s (the
# pipelining that smaller batches allow costs more than it gains). At most half the receivers' time guard: a node
# may take another's batch before the rig's clock steps in it have reached it.
BATCH_MAX_S = 0.5


@dataclass
class _Ahead:
    """The rig as it stood at the step after a participant's run, kept while the fast clock settles that run beside
    the steps computed on from it (SimClockMaster.overlap): if a command other than the run's own arrives
    meanwhile (another node's reaction to the run), those steps are undone and computed again with it, so it acts
    at the step it would have had the rig waited."""

    sim: bytes  # the TruthSim, pickled (five times cheaper than a deep copy; unpickled only to undo)
    verdict: m.Interlock | None  # the gate's last verdict
    held: bool
    steps: int
    batch: int  # the open batch's length
    clock: tuple[float, int, int]  # SimClockMaster.position()
    fence: frozenset[str]
    camera: tuple[int, dict[str, Any]] | None  # CameraFeed.state()
    taken: list[tuple[float, int, str, Callable[[], None]]] = field(default_factory=list)  # commands applied since
    permits: list[m.Interlock] = field(default_factory=list)  # permits taken since


@dataclass
class PaceStats:
    steps: int = 0
    missed: int = 0
    worst_late_s: float = 0.0
    ledger_rounds: int = 0  # fast mode: delivery-ledger queries the clock master made (bridge/clock.py)


class CameraFeed:
    """Renders and publishes synthetic camera frames: in real time on its own thread (`offer`), dropping a frame
    (counted) rather than holding up the 100 Hz loop; in fast mode inline (`render`, then `put` once the clock
    master allows), so the frames are part of the deterministic run."""

    def __init__(self, node: Node, cfg: RigConfig, threaded: bool):
        import cv2

        from rig.camera import CameraConfig, SyntheticCamera   # cv2 only when a camera is configured

        # One thread: a frame's operations are small, and on a shared 2-core machine OpenCV's pool costs more CPU
        # (and time) than it saves (bench/camera.py: ~15 % of the camera path).
        cv2.setNumThreads(1)

        ccfg = CameraConfig.from_dict(cfg.camera or {}, origin=f"{cfg.source} [camera]")
        self.camera = SyntheticCamera(ccfg)
        self.every = max(1, round(1.0 / (ccfg.fps * cfg.sim.step_s)))
        self._node, self._encoding = node, cfg.sim.camera_encoding
        self._shape = (ccfg.height, ccfg.width, 3)
        self._index = 0
        self._jobs: queue.Queue[tuple[Any, ...] | None] = queue.Queue(maxsize=1)
        self._thread = threading.Thread(target=self._work, name="rig-camera", daemon=True) if threaded else None
        if self._thread:
            self._thread.start()

    def offer(self, t_msg: float, t_sim: float, theta: float, omega: float, blackout: bool) -> None:
        """Real time: the camera thread renders and puts the frame, unless it is still on the last one."""
        try:
            self._jobs.put_nowait((t_msg, t_sim, theta, omega, blackout, self.next_index()))
        except queue.Full:
            self._node.count("camera_frames_dropped")  # its index is taken: the indices count camera frames

    def _work(self) -> None:
        while (job := self._jobs.get()) is not None:
            self.put(self.render(*job))

    def state(self) -> tuple[int, dict[str, Any]]:
        """What a frame changes (the next index, the read noise's generator): kept by a fast rig stepping ahead."""
        return self._index, self.camera.rng_state

    def restore(self, state: tuple[int, dict[str, Any]]) -> None:
        self._index, self.camera.rng_state = state

    def next_index(self) -> int:
        """The next frame's index: each frame offered or rendered takes one, a dropped one too."""
        index, self._index = self._index, self._index + 1
        return index

    def render(self, t_msg: float, t_sim: float, theta: float, omega: float, blackout: bool,
               index: int) -> m.CameraFrame | None:
        """Frame `index` as it goes on the bus (None, counted, if it would not encode)."""
        import cv2

        from rig.camera import JPEG_QUALITY

        img = np.zeros(self._shape, np.uint8) if blackout else self.camera.render(theta, omega, t_sim)
        if self._encoding == "raw-bgr8":
            data = img.tobytes()
        else:
            jpeg = self._encoding == "jpeg"
            params = [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY] if jpeg else []
            ok, buf = cv2.imencode(".jpg" if jpeg else ".png", img, params)
            if not ok:
                self._node.count("camera_encode_errors")
                return None
            data = buf.tobytes()
        return m.CameraFrame(t=t_msg, source="sim", frame_index=index, width=img.shape[1], height=img.shape[0],
                             encoding=self._encoding, data=data)

    def put(self, frame: m.CameraFrame | None) -> None:
        """Publish a rendered frame (nothing for one that would not encode: counted by `render`)."""
        if frame is not None:
            self._node.publish(self._node.keys.camera_frame, frame)

    def close(self) -> None:
        if self._thread:
            self._jobs.put(None)
            self._thread.join(timeout=2)


class RigNode:
    """One TruthSim behind one bridge Node."""

    def __init__(self, node: Node, cfg: RigConfig, seed: int | None = None, fast: bool = False,
                 camera: bool = True, emulate_em: bool = False, fresh_s: float = InterlockConfig.fresh_s,
                 frame_chain: tuple[str, ...] = ()):
        """`frame_chain` (fast mode): the nodes that must have handled a camera frame before the next one, the
        encoder and the router (empty: every node)."""
        self.node, self.cfg, self.fast = node, cfg, fast
        self.frame_chain = frame_chain
        self._hw_faces = frozenset(cfg.em.fitted_faces) if emulate_em else frozenset()
        self.sim = TruthSim(cfg, seed)
        self.t0 = 0.0                   # testbed time of sim time 0 (Unix time in real-time mode)
        self.camera = CameraFeed(node, cfg, threaded=not fast) if (camera and cfg.camera is not None) else None
        self._pending: list[tuple[float, int, str, Callable[[], None]]] = []  # (stamp, arrival, key, action)
        self._lock = threading.Lock()
        self._seq = 0
        self._woken_seq = 0  # fast mode: the arrival count when participants were last woken (see _apply_pending)
        self._ahead: _Ahead | None = None  # fast mode: steps computed beside a settle (see _Ahead)
        keys = node.keys
        self._sun = [keys.sun(f, "sim") for f in range(6)]
        self._gyro = [keys.gyro(f, "sim") for f in range(6)]
        self._sun_hw = [keys.sun(f, "hw") for f in range(6)]
        self._gyro_hw = [keys.gyro(f, "hw") for f in range(6)]
        self._mag, self._truth, self._pressure = keys.mag("sim"), keys.truth("sim"), keys.pressure("sim")
        self._ppu = keys.ppu("sim")
        self.gate = PermitGate(fresh_s)
        self._permits: list[m.Interlock] = []  # fast mode: heard, not yet certainly complete (see module doc)
        self._held = False  # the gate is holding a command at 0 (said once per closure)
        node.subscribe(keys.interlock, self._on_interlock, m.Interlock)
        node.subscribe(keys.thruster_cmd, self._on_thrusters, m.ThrusterCommand)
        node.subscribe(keys.ppu_cmd, self._on_hv, m.PpuCommand)
        node.subscribe(keys.lamp_cmd, self._on_lamp, m.LampCommand)
        node.subscribe(keys.fault, self._on_fault, m.FaultInjection)

    # --- commands: queued from Zenoh's threads, applied by the loop between steps ----------------------------

    def _enqueue(self, t: float, key: str, action: Callable[[], None]) -> None:
        with self._lock:
            self._pending.append((t, self._seq, key, action))
            self._seq += 1

    def _mark_woken(self) -> None:
        with self._lock:
            self._woken_seq = self._seq

    def _apply_pending(self, before: float, fence: frozenset[str] | None = None) -> None:
        """Apply, in stamp order, the commands stamped before testbed time ``before``. While the fast clock's
        settle of a participant's run goes on beside the steps (`fence`, SimClockMaster.overlap), of what came
        after the wake only the run's own messages (on the keys in `fence`) are taken; anything else makes the rig
        undo those steps once the settle is over (_end_ahead)."""
        with self._lock:
            due = [p for p in self._pending if p[0] < before
                   and (fence is None or p[1] < self._woken_seq or p[2] in fence)]
            taken = {p[1] for p in due}
            self._pending = [p for p in self._pending if p[1] not in taken]
            if self._ahead is not None:
                self._ahead.taken += due
        for _t, _seq, _key, action in sorted(due, key=lambda p: p[:2]):
            try:
                action()
            except Exception:   # a bug in one command's handling must not stop the rig
                self.node.count("callback_errors")
                log.exception("rig: applying a command failed")

    def _refuse(self, what: str, error: Exception, **data: Any) -> None:
        self.node.count("commands_rejected")
        self.node.event("error", "command_rejected", f"rig refused {what}: {error}", **data)

    def _on_thrusters(self, msg: m.ThrusterCommand, key: str) -> None:
        def apply() -> None:
            try:
                self.sim.command_thrusters(msg.levels)
            except ValueError as e:
                self._refuse("thruster command", e, levels=list(msg.levels))
        self._enqueue(msg.t, key, apply)

    def _on_interlock(self, msg: m.Interlock, _key: str) -> None:
        if not self.fast:
            self.gate.update(msg)
            return
        with self._lock:
            self._permits.append(msg)

    def _take_permits(self, settled_t: float) -> None:
        """Fast mode: the interlock verdicts stamped up to the last settled instant, in stamp order."""
        with self._lock:
            due = sorted((p for p in self._permits if p.t <= settled_t + EPS), key=lambda p: p.t)
            self._permits = [p for p in self._permits if p.t > settled_t + EPS]
            if self._ahead is not None:
                self._ahead.permits += due
        for p in due:
            self.gate.update(p)

    def _gate_thrusters(self, now: float) -> None:
        """Hold every thruster at 0 while the interlock's gate is closed at testbed time `now`."""
        why = self.gate.closed_because(now)
        if not why:
            self._held = False
            return
        commands = self.sim.thrusters.commands
        if any(c > 0.0 for c in commands):
            self.sim.command_thrusters([0.0] * len(commands))
            self.node.count("thrust_interlocked")
            if not self._held:
                self._held = True
                self.node.event("critical", "interlock", f"rig thrusters held at 0: {why}", reason=why, t=now)

    def _on_hv(self, msg: m.PpuCommand, key: str) -> None:
        def apply() -> None:
            why = self.gate.closed_because(self.t0 + self.sim.t) if msg.hv_on else ""
            if why:  # HV on is thrust-making: only with the interlock's permit (HV off always passes)
                self.node.count("thrust_interlocked")
                self.node.event("critical", "interlock", f"rig PPU: HV on refused: {why}", reason=why,
                                operator=msg.operator)
                return
            if msg.hv_on != self.sim.thrusters.hv_on:
                self.node.event("info", "ppu_hv", f"rig PPU: HV {'on' if msg.hv_on else 'off'} "
                                f"({msg.operator or 'no operator named'})", hv_on=msg.hv_on, operator=msg.operator)
            self.sim.command_hv(msg.hv_on)
        self._enqueue(msg.t, key, apply)

    def _on_lamp(self, msg: m.LampCommand, key: str) -> None:
        def apply() -> None:
            try:
                state = self.sim.command_lamp(on=msg.on, intensity=msg.intensity, azimuth_deg=msg.azimuth_deg,
                                              distance_m=msg.distance_m,
                                              path_rate_deg_s=msg.rate_deg_s if msg.mode == "circle" else 0.0)
            except ValueError as e:
                self._refuse("lamp command", e)
                return
            self.node.event("info", "lamp", f"lamp {'on' if state.on else 'off'} at {state.azimuth_deg:.1f} deg, "
                            f"{state.path_rate_deg_s:.2f} deg/s, intensity {state.intensity:g}")
        self._enqueue(msg.t, key, apply)

    def _on_fault(self, msg: m.FaultInjection, key: str) -> None:
        def apply() -> None:
            if msg.kind == "clear":
                self.sim.clear_faults(msg.target)
                self.node.event("info", "fault_cleared", f"faults on {msg.target} cleared", target=msg.target)
                return
            end = math.inf if msg.t_end is None else msg.t_end - self.t0
            try:
                self.sim.inject(Fault(msg.target, msg.kind, msg.t_start - self.t0, end, msg.value))
            except ValueError as e:
                self._refuse("fault injection", e, target=msg.target, fault_kind=msg.kind)
                return
            self.node.event("info", "fault_scheduled", f"fault {msg.kind} on {msg.target} scheduled",
                            target=msg.target, fault_kind=msg.kind, value=msg.value, t_start=msg.t_start,
                            t_end=msg.t_end)
        self._enqueue(msg.t, key, apply)

    # --- fast mode: steps computed beside a settle -------------------------------------------------------------

    def _begin_ahead(self, master: SimClockMaster, stats: PaceStats) -> None:
        """Keep the rig's state at this step (right after the clock reached it, before its commands are applied)."""
        assert master.fence is not None
        with self._lock:
            self._ahead = _Ahead(pickle.dumps(self.sim, pickle.HIGHEST_PROTOCOL), self.gate.last, self._held,
                                 stats.steps, self.node.batch_length(), master.position(), master.fence,
                                 self.camera.state() if self.camera is not None else None)

    def _end_ahead(self, master: SimClockMaster, stats: PaceStats) -> bool:
        """Wait for the settle beside the steps to end; True if the steps since `_begin_ahead` had to be undone
        (a command other than the run's own, or a permit the settle completed, arrived meanwhile): the rig then
        stands at that step again, to apply its commands and step on."""
        master.end_overlap()
        with self._lock:
            ahead, self._ahead = self._ahead, None
            if ahead is None:
                return False
            late = any(p[1] >= self._woken_seq and p[2] not in ahead.fence for p in self._pending)
            late = late or any(p.t <= master.settled_t + EPS for p in self._permits)
            if not late:
                return False
            self._pending += ahead.taken
            self._permits += ahead.permits
        self.sim, self.gate.last = pickle.loads(ahead.sim), ahead.verdict
        self._held, stats.steps = ahead.held, ahead.steps
        if self.camera is not None and ahead.camera is not None:
            self.camera.restore(ahead.camera)
        self.node.rewind_batch(ahead.batch)
        master.rewind(ahead.clock)
        self.node.count("steps_redone")
        return True

    # --- publishing -----------------------------------------------------------------------------------------------

    def _publish_reading(self, r: SensorReading, t: float, value: Reading, source: str) -> None:
        """`source` "hw" (a fitted face's own reading, on its hw/ key) or "sim"."""
        hw = source == "hw"
        if r.kind == "sun":
            key = (self._sun_hw if hw else self._sun)[r.face]
        elif r.kind == "gyro":
            key = (self._gyro_hw if hw else self._gyro)[r.face]
        else:
            key = self._mag
        self.node.publish(key, bus_messages.reading(r, t, value, source))

    def publish(self, tick: Tick) -> None:
        node, t0 = self.node, self.t0
        for r in tick.readings:
            t = t0 + r.t
            hw = r.kind != "mag" and r.face in self._hw_faces
            if hw and not r.dead:
                self._publish_reading(r, t, r.value, "hw")
            if not (r.dead and not hw):
                self._publish_reading(r, t, r.clean if hw else r.value, "sim")
        if tick.truth is not None:
            node.publish(self._truth, bus_messages.truth(tick.truth, t0))
        if tick.thrusters is not None:
            th = tick.thrusters
            node.publish(node.keys.thrusters, m.ThrusterState(t=t0 + th.t, source="sim", commanded=list(th.commands),
                                                              actual=list(th.actual), torque=th.torque_Nm))
        if tick.ppu is not None:
            node.publish(self._ppu, m.PpuTelemetry(t=t0 + tick.t, source="sim", **tick.ppu._asdict()))
        if tick.lamp is not None:
            node.publish(node.keys.lamp, bus_messages.lamp(tick.lamp, t0))
        if tick.gauge is not None:
            node.publish(self._pressure, bus_messages.pressure(tick.gauge, self.cfg.chamber.gauge, t0))
        for fault, phase in tick.fault_events:
            node.event("warning" if phase == "start" else "info", f"fault_{phase}",
                       f"fault {fault.kind} on {fault.target} {'begins' if phase == 'start' else 'ends'}",
                       target=fault.target, fault_kind=fault.kind, value=fault.value)

    def _shot(self, tick: Tick) -> tuple[float, float, float, float, bool] | None:
        """What the camera sees at this step, if a frame is due (CameraFeed.offer's and render's arguments)."""
        if self.camera is None or round(tick.t / self.sim.dt) % self.camera.every:
            return None
        sim = self.sim
        return self.t0 + tick.t, tick.t, sim.body.angle, sim.body.w[2], sim.faults.camera_blackout(tick.t)

    def _render(self, shot: tuple[float, float, float, float, bool]) -> m.CameraFrame | None:
        """Fast mode: the due frame, rendered beside the encoder's work on the last one and the router's on the
        steps (put first, unless a run's settle holds them back), or beside that settle."""
        assert self.camera is not None
        if self._ahead is None:
            self.node.flush()
        return self.camera.render(*shot, self.camera.next_index())

    def _put_frame(self, master: SimClockMaster, frame: m.CameraFrame | None) -> None:
        """Fast mode: put the frame once the last frame's angle has been handled (in a batch of its own, so the
        encoder starts on it at once): the router's camera-vs-simulation staleness (0.3 s) then never depends on
        how fast the encoder ran (bridge/routing.py)."""
        assert self.camera is not None
        master.settle(self.frame_chain)
        self.camera.put(frame)
        self.node.flush()

    # --- loops ----------------------------------------------------------------------------------------------------

    def run(self, duration_s: float | None, stop: threading.Event, participants: tuple[str, ...] = (),
            members: tuple[str, ...] = ()) -> PaceStats:
        try:
            if self.fast:
                return self._run_fast(duration_s, stop, participants, members)
            return self._run_realtime(duration_s, stop)
        finally:
            if self.camera is not None:
                self.camera.close()

    def _run_fast(self, duration_s: float | None, stop: threading.Event, participants: tuple[str, ...],
                  members: tuple[str, ...]) -> PaceStats:
        stats = PaceStats()
        master = self.node.clock or rig_clock(True, participants, members)(self.node)
        assert isinstance(master, SimClockMaster), "a fast rig's node is constructed with rig_clock(True, ...)"
        self.node.start()
        once, finished = threading.Lock(), threading.Event()

        def stop_master() -> None:
            if once.acquire(blocking=False):
                master.stop()

        def watch() -> None:   # a stop request must also end a wait for a participant that never comes
            while not finished.wait(0.2):
                if stop.is_set():
                    stop_master()
                    return

        watcher = threading.Thread(target=watch, name="rig-stop-watch", daemon=True)
        watcher.start()
        try:
            master.overlap(self._mark_woken)
            master.join()
            # What the steps between two control instants publish goes out as one batch (bridge.node): the master
            # puts it before it waits for the ledgers, or after `batch_steps` steps (BATCH_MAX_S).
            skew_s = self.node.max_skew_s
            batch_steps = max(1, int(min(BATCH_MAX_S, math.inf if skew_s is None else skew_s / 2) / self.sim.dt + EPS))
            with self.node.batch():
                redone = False  # back at a step whose clock had been reached (_end_ahead)
                while not stop.is_set() and (duration_s is None or self.sim.t < duration_s - 1e-9):
                    if not redone:
                        tick = self.sim.observe()
                        self.publish(tick)
                        shot = self._shot(tick)
                        frame = self._render(shot) if shot is not None else None
                        boundary = stats.steps % batch_steps == 0
                        if self._ahead is not None and (boundary or shot is not None or master.wakes_at(self.sim.t)
                                                        or master.overlap_over()):
                            if redone := self._end_ahead(master, stats):  # before anything goes out
                                continue
                            boundary = True  # what waited for the settle goes out now: the router starts on it
                        if shot is not None:
                            self._put_frame(master, frame)
                        if stats.steps == 0:
                            self.node.flush()
                            time.sleep(_FIRST_PUT_SETTLE_S)
                        elif boundary:
                            self.node.flush()
                        if not master.wait_until(self.sim.t):
                            break
                        if master.fence is not None and self._ahead is None:  # a run's settle has begun
                            self._begin_ahead(master, stats)
                    redone = False
                    self._take_permits(master.settled_t)
                    self._apply_pending(self.sim.t, master.fence)
                    self._gate_thrusters(self.sim.t)
                    self.sim.advance()
                    stats.steps += 1
        finally:
            finished.set()
            watcher.join()
            stop_master()
            stats.ledger_rounds = master.rounds
        return stats

    def _run_realtime(self, duration_s: float | None, stop: threading.Event) -> PaceStats:
        sim, stats = self.sim, PaceStats()
        clock = self.node.clock or rig_clock(False)(self.node)
        assert isinstance(clock, WallClock), "a real-time rig's node is constructed with rig_clock(False)"
        self.node.start()
        if self.cfg.sim.realtime_priority:
            _raise_priority(self.node)
        self.t0 = t0 = clock.now()
        dt = sim.dt
        while not stop.is_set() and (duration_s is None or sim.t < duration_s - 1e-9):
            slot = t0 + sim.t
            if not clock.wait_until(slot):
                break
            self._apply_pending(math.inf)
            self._gate_thrusters(slot)
            tick = sim.observe()
            self.publish(tick)
            if self.camera is not None and (shot := self._shot(tick)) is not None:
                self.camera.offer(*shot)
            sim.advance()
            stats.steps += 1
            late = time.time() - (slot + dt)
            if late > 0.0:
                stats.missed += 1
                stats.worst_late_s = max(stats.worst_late_s, late)
                self.node.count("loop_overruns")
        return stats


def rig_clock(fast: bool, participants: tuple[str, ...] = (), members: tuple[str, ...] = ()
              ) -> Callable[[Node], SimClockMaster | WallClock]:
    """The rig node's clock (`Node(..., clock=rig_clock(fast, ...))`): the fast-mode clock master, waiting for
    `participants` and the ledgers of `members` (bridge/clock.py), or the wall clock."""
    if fast:
        return lambda node: SimClockMaster(node, participants, t0=0.0, members=members)
    return WallClock


def _raise_priority(node: Node) -> None:
    """SCHED_FIFO for the calling (stepping) thread only; Zenoh's and the camera's threads keep normal priority."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))
    except (AttributeError, OSError) as e:
        node.event("warning", "realtime_priority", f"rig keeps normal scheduling: {e}")
