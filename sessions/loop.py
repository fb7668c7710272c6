"""A chamber procedure flown in one process, with no bus: the fast path for Monte Carlo campaigns.

The procedure runs on the very ProcedureContext of the bus (sessions/runner.py): same steps, commands, checks and
aborts. Only what it talks to changes: `LoopBus` stands in for its node (publish and subscribe between objects of
one process, the testbed's key expressions and message types), and `LoopTestbed` for the rest of the testbed: the
rig's truth simulator and the virtual EM (rig.em.EmComputer) stepped together, the EM's telemetry turned into bus
messages by the link's own bridge map, ground commands into link records by the same map, and the sensors the EM
lacks fed to it as the source router does. Its clock is the simulation: a procedure that waits steps the rig.
The thrust interlock works as on the bus: the router's authority (bridge/interlock.py) judges each of the simulated
chamber's gauge readings and publishes its verdict to the procedure, and the rig's thrusters are held at 0 without a
fresh permit.

What the bus adds and this loop leaves out: the link's quantisation of commands and telemetry, the camera and the
vision encoder (the truth is the simulator's), and delivery through Zenoh. `hil run` of the same row shows how
much that changes the figures (sessions/campaign.py).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import msgspec
import zenoh

from bridge import messages as m
from bridge.em_model import N_FACES
from bridge.interlock import InterlockAuthority, InterlockConfig, PermitGate
from bridge.keys import EM_RECORDS, Keys
from fsw_link import BridgeMap, Record
from rig import bus_messages
from rig.config import RigConfig
from rig.em import EmComputer, FswParam
from rig.truth import TruthSim

Handler = Callable[[Any, str], None]


class LoopBus:
    """The node a ProcedureContext talks to, inside one process: typed publish/subscribe on the rig's keys."""

    def __init__(self, rig: str = "rig1", name: str = "loop") -> None:
        self.keys = Keys(rig)
        self.name = name
        self._subs: list[tuple[zenoh.KeyExpr, Handler, type[m.Msg] | None]] = []
        self._routes: dict[str, list[tuple[Handler, type[m.Msg] | None]]] = {}
        self.events: list[m.SessionEvent] = []
        self.counters: dict[str, float] = {}
        self.now: Callable[[], float] = lambda: 0.0

    def subscribe(self, key: str, callback: Handler, msg_type: type[m.Msg] | None = None) -> Any:
        sub = (zenoh.KeyExpr(key), callback, msg_type)
        self._subs.append(sub)
        self._routes.clear()
        return sub

    def unsubscribe(self, sub: Any) -> None:
        if sub in self._subs:
            self._subs.remove(sub)
            self._routes.clear()

    def publish(self, key: str, msg: m.Msg) -> None:
        route = self._routes.get(key)
        if route is None:
            ke = zenoh.KeyExpr(key)
            route = self._routes[key] = [(cb, tp) for expr, cb, tp in self._subs if expr.intersects(ke)]
        for callback, msg_type in route:
            if msg_type is None or isinstance(msg, msg_type):
                callback(msg, key)

    def event(self, severity: m.Severity, kind: str, text: str, **data: Any) -> None:
        msg = m.SessionEvent(t=self.now(), source="sim", severity=severity, node=self.name, kind=kind, text=text,
                             data=data)
        self.events.append(msg)
        self.publish(self.keys.session("event"), msg)

    def count(self, name: str, n: float = 1) -> None:
        self.counters[name] = self.counters.get(name, 0.0) + n


class LoopTestbed:
    """The rig and the virtual EM stepped in one loop, answering the procedure through a LoopBus; also its clock."""

    def __init__(self, cfg: RigConfig, param: FswParam, bus: LoopBus, seed: int) -> None:
        self.sim = TruthSim(cfg, seed=seed)
        self.em = EmComputer(param, cfg.em)
        self.bus = bus
        self.map = BridgeMap.load()
        self._assembler = self.map.cycle("sim")
        self._stopped = False
        keys = bus.keys
        self._truth_key, self._lamp_key = keys.truth(), keys.lamp
        self._gyro_keys = [keys.gyro(face) for face in range(N_FACES)]
        self._tlm = {name: keys.em_telemetry(name) for name in EM_RECORDS}
        bus.now = self.now
        self.interlock = InterlockAuthority(bus, InterlockConfig(), lambda: "sim")  # type: ignore[arg-type]
        self.gate = PermitGate(InterlockConfig.fresh_s)
        bus.subscribe(keys.interlock, lambda msg, _k: self.gate.update(msg), m.Interlock)
        bus.subscribe(keys.em_cmd, self._on_ground_command, m.GroundCommand)
        bus.subscribe(keys.lamp_cmd, self._on_lamp, m.LampCommand)
        self.refused: list[str] = []

    # --- the Clock protocol --------------------------------------------------------------------------------------

    def now(self) -> float:
        return self.sim.t

    def wait_until(self, t: float) -> bool:
        while self.sim.t < t - 1e-9 and not self._stopped:
            self._step()
        return not self._stopped

    def stop(self) -> None:
        self._stopped = True

    # --- what the procedure commands -----------------------------------------------------------------------------

    def _on_ground_command(self, msg: m.GroundCommand, _key: str) -> None:
        try:
            name, values = self.map.ground_command(msg)
        except ValueError as exc:
            self.refused.append(str(exc))
            return
        self.em.handle(name, values)

    def _on_lamp(self, msg: m.LampCommand, _key: str) -> None:
        try:
            self.sim.command_lamp(on=msg.on, intensity=msg.intensity, azimuth_deg=msg.azimuth_deg,
                                  distance_m=msg.distance_m, path_rate_deg_s=msg.rate_deg_s if msg.mode == "circle"
                                  else 0.0)
        except ValueError as exc:
            self.refused.append(f"lamp command: {exc}")

    # --- one step of the rig, and the EM when its clock says so --------------------------------------------------

    def _step(self) -> None:
        due = self.em.next_cycle_t()
        tick = self.sim.step()
        latch, fitted = self.em.latch, self.em.latch.fitted
        for r in tick.readings:
            if r.kind != "mag" and r.face not in fitted:
                latch.inject(r.kind, r.face, r.value, True)     # the router feeds what the EM lacks
            else:
                latch.hardware(r.kind, r.face, r.value, r.t)
            if r.kind == "gyro":
                self.bus.publish(self._gyro_keys[r.face], bus_messages.reading(r, r.t, float(r.value)))
        if tick.truth is not None:
            self.bus.publish(self._truth_key, bus_messages.truth(tick.truth))
        if tick.gauge is not None:
            self.interlock.on_pressure("sim", bus_messages.pressure(tick.gauge, self.sim.cfg.chamber.gauge))
        if tick.lamp is not None:
            self.bus.publish(self._lamp_key, bus_messages.lamp(tick.lamp))
        if tick.t + 1e-9 < due:
            return
        self.em.cycle()
        self.sim.command_thrusters(self.em.thr_cmd if self.gate.open(tick.t) else [0.0] * len(self.em.thr_cmd))
        seq = (self.em.fsw.time_cntr - 1) % 256          # the link's per-record sequence number
        for name, values in self.em.telemetry():
            try:
                done = self._assembler.push(Record(name, values, seq=seq, t=tick.t))
            except msgspec.ValidationError:          # a NaN filter state: the link cannot send it either
                self.bus.count("tlm_refused")
                continue
            for record, msg in done:
                key = self._tlm.get(record)
                if key is not None:
                    self.bus.publish(key, msg)
