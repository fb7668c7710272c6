"""Sensor-source routing: for every sensor channel and for the truth angle, choose hardware or simulation.

Each channel has two inputs and one output on the bus:

    hw/sensor/sun/<f>  (the EM's own sensor; on the embedded testbed, the rig emulating that hardware)
    sim/sensor/sun/<f> (the truth simulator's model of the same sensor)      -->  sensor/sun/<f>  (selected)

and for the truth, `vision/angle` (the camera encoder, as hw) and `sim/truth/attitude` -> `truth/attitude`; and the
PPU's feedback, channel `ppu`: `hw/actuator/ppu` (the EM link) and `sim/actuator/ppu` (the rig's model) ->
`actuator/ppu`, never injected (the EM's PPU is its own). Its default is `hw`: the PPU exists on the EM (the
virtual EM's stands in for it), and it reports once a 2 Hz cycle, slower than `auto`'s `stale_s` allows. For the
chamber, `hw/chamber/pressure` (a gauge controller, chamber/) and `sim/chamber/pressure` (rig/chamber.py) ->
`chamber/pressure`; the router also hosts the thrust interlock's authority (bridge/interlock.py), fed every chamber
sample of either origin.
The selected stream is what the dashboard and the recorder call the channel, each sample keeping its `source`.
Whenever a channel's selected source is the simulation, every selected sample is also sent to the EM as a
`SensorInjection` (`em/inject/<channel>`, through the link), so the EM flies on it in place of the sensor it lacks or lost;
when the hardware is back the link is told to stop injecting (`active=False`).

Modes: `hw` and `sim` are fixed; `auto` uses the hardware while it is present and healthy and fails over to the
simulation when it goes silent or out of its limits, and back once the hardware has been healthy for `recover_s`.

Time is testbed time throughout, never arrival time: "silent" means no good hardware sample stamped within
`stale_s` of the newest simulated sample's `t` (the simulated stream is the testbed clock's own tick, stamped by the
same clock as the hardware's samples), so a router that is itself descheduled for a while, and then reads a burst,
judges the same as one that kept up. In real time the hardware must also have been silent for `stale_s` by the
router's own clock (no good sample *received*), so a camera encoder whose angles come late under load, but keep
coming, is not taken for a dead one; in fast mode, where the lockstep bounds every lag, the stamps alone decide, so
the decision is the same in every run. `stale_s` defaults to 0.3 s, under the EM's 0.5 s control cycle, so a real
dropout switches within one cycle, while jitter below 0.3 s never does. The way back has hysteresis: the hardware
must deliver good samples with no gap over `stale_s` for `recover_s` (default 1 s) of testbed time, not merely a few
samples, so a flaky sensor does not flip the channel back and forth. Samples stamped far from the router's clock
never reach this logic (bridge.node refuses them). Every switch is a SessionEvent and a
SourceSelection on `routing/<channel>`; an operator changes a channel's mode with a SourceSelection on
`routing/set/<channel>`.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field
from typing import Callable, Literal

from bridge import messages as m
from bridge.em_model import N_FACES, EMConfig
from bridge.clock import SimClock
from bridge.interlock import InterlockAuthority, InterlockConfig
from bridge.node import Node

Mode = Literal["hw", "sim", "auto"]
SENSOR_CHANNELS = tuple([f"sun/{f}" for f in range(N_FACES)] + [f"gyro/{f}" for f in range(N_FACES)] + ["mag"])
ROUTED_CHANNELS = SENSOR_CHANNELS + ("ppu",)  # hw/ and sim/ under the same key (Keys.channel)
CHANNELS = ("truth",) + ROUTED_CHANNELS + ("chamber",)  # chamber: routed too, beside the interlock (Router)


def within_limits(msg: m.Msg, em: EMConfig) -> str:
    """Why a hardware sample cannot be trusted (beyond the ranges of the EM model's sensors), or '' if it can."""
    if isinstance(msg, m.TruthAttitude):
        return "" if math.isfinite(msg.angle_deg) else "non-finite angle"
    if isinstance(msg, m.VisionAngle):
        return f"camera lost: {msg.reason or 'no angle'}" if msg.lost or msg.angle_deg is None else ""
    if isinstance(msg, m.SunSensor):
        ok = math.isfinite(msg.voltage_mv) and -50.0 <= msg.voltage_mv <= em.sun_max_mV
        return "" if ok else f"sun sensor reads {msg.voltage_mv} mV"
    if isinstance(msg, m.Gyro):
        ok = (math.isfinite(msg.rate_rad_s) and abs(msg.rate_rad_s) <= math.radians(em.gyro_range_deg_s)
              and not msg.saturated)
        return "" if ok else f"gyro reads {msg.rate_rad_s} rad/s (saturated={msg.saturated})"
    if isinstance(msg, m.Magnetometer):
        ok = all(math.isfinite(b) for b in msg.b_tesla) and math.hypot(*msg.b_tesla) <= em.mag_range_uT * 1e-6
        return "" if ok else f"field {msg.b_tesla} T out of range"
    if isinstance(msg, m.ChamberPressure):
        return "" if msg.status == "ok" and msg.pressure_pa is not None else f"gauge {msg.gauge}: {msg.status}"
    return ""


def vision_to_truth(msg: m.VisionAngle) -> m.TruthAttitude:
    """The camera's Z angle as a truth sample (the camera sees no x/y tilt, so those are taken as zero)."""
    from bridge.attitude import quat_z  # here, not at import: numpy would hold `hil route`'s first heartbeat back

    return m.TruthAttitude(t=msg.t, source="vision", q=quat_z(math.radians(msg.angle_deg or 0.0)),
                           w=(0.0, 0.0, math.radians(msg.rate_deg_s or 0.0)), angle_deg=msg.angle_deg or 0.0,
                           rate_deg_s=msg.rate_deg_s or 0.0)


def injection_for(channel: str, msg: m.Msg, active: bool = True) -> m.SensorInjection | None:
    """The link's sensor injection carrying a selected sample to the EM (None for the truth channel)."""
    if isinstance(msg, m.SunSensor):
        return m.SensorInjection(t=msg.t, source=msg.source, channel="sun", face=msg.face,
                                 values=[msg.voltage_mv], active=active)
    if isinstance(msg, m.Gyro):
        return m.SensorInjection(t=msg.t, source=msg.source, channel="gyro", face=msg.face,
                                 values=[msg.rate_rad_s], active=active)
    if isinstance(msg, m.Magnetometer):
        return m.SensorInjection(t=msg.t, source=msg.source, channel="mag", face=0,
                                 values=list(msg.b_tesla), active=active)
    return None


@dataclass
class ChannelRoute:
    """The state of one channel's source selection."""

    channel: str
    mode: Mode
    selected: Literal["hw", "sim"]
    last_good_hw_t: float = -math.inf
    last_good_hw_rx: float = -math.inf  # the router's clock when it received that sample
    healthy_since: float | None = None  # testbed time since which the hardware has been good without a gap
    switches: int = 0
    last_hw: m.Msg | None = field(default=None, repr=False)
    # A switch decided at t applies to the samples of later instants: which of the two samples of instant t is
    # handled first (their keys arrive in no fixed order) then never changes what is selected for t.
    previous: Literal["hw", "sim"] | None = None
    switched_at: float = -math.inf
    last_hw_out_t: float = -math.inf  # newest hardware sample forwarded (an older simulated one is not)
    injecting: bool = False

    def source_at(self, t: float) -> Literal["hw", "sim"]:
        """The source selected for the samples of instant `t`."""
        return self.previous if self.previous is not None and t <= self.switched_at + 1e-9 else self.selected


@dataclass(frozen=True)
class RoutingConfig:
    """Per-channel modes, the failover thresholds, the EM model whose sensor ranges judge hardware samples, and the
    interlock the router's authority applies."""

    modes: dict[str, Mode]
    stale_s: float = 0.3
    recover_s: float = 1.0
    em: EMConfig = field(default_factory=EMConfig)
    interlock: InterlockConfig = field(default_factory=InterlockConfig)

    def __post_init__(self) -> None:
        for ch, mode in self.modes.items():
            if ch not in CHANNELS:
                raise ValueError(f"sources: unknown channel {ch!r} (expected one of {', '.join(CHANNELS)})")
            if mode not in ("hw", "sim", "auto"):
                raise ValueError(f"sources.{ch}: mode must be hw, sim or auto, not {mode!r}")
        if not (self.stale_s > 0 and self.recover_s >= 0):
            raise ValueError(f"routing: stale_s must be > 0 and recover_s >= 0 (got {self.stale_s}, {self.recover_s})")

    @classmethod
    def for_em(cls, em: EMConfig, truth: Mode = "auto", **kw) -> "RoutingConfig":
        """The testbed default: the EM's fitted sensors `auto`, the rest (and the fed field) `sim`."""
        modes: dict[str, Mode] = {"truth": truth, "mag": "sim", "ppu": "hw"}
        for f in range(N_FACES):
            modes[f"sun/{f}"] = modes[f"gyro/{f}"] = "auto" if em.is_fitted(f) else "sim"
        return cls(modes=modes, em=em, **kw)


class Router:
    """Selects, republishes and injects every channel; one instance serves a rig."""

    def __init__(self, node: Node, config: RoutingConfig) -> None:
        self.node = node
        self.config = config
        self._lock = threading.Lock()
        self._lockstep = isinstance(node.clock, SimClock)
        # An `auto` channel starts on the simulation and takes the hardware once it has proved healthy.
        self.routes = {ch: ChannelRoute(ch, mode, "hw" if mode == "hw" else "sim")
                       for ch, mode in ((c, config.modes.get(c, "sim")) for c in CHANNELS)}
        k = node.keys
        for ch in ROUTED_CHANNELS:
            node.subscribe(k.channel(ch, "hw"), self._handler(ch, "hw"))
            node.subscribe(k.channel(ch, "sim"), self._handler(ch, "sim"))
        # The interlock trusts the simulated chamber only on a testbed configured all-simulated for it: an operator's
        # switch of the channel to sim (or `auto`'s fallback) changes what is shown, never what may fire.
        trusted = "sim" if config.modes.get("chamber", "sim") == "sim" else "hw"
        self.interlock = InterlockAuthority(node, config.interlock, lambda: trusted)
        for origin in ("hw", "sim"):
            node.subscribe(k.pressure(origin), self._chamber_handler(origin), m.ChamberPressure)
        node.subscribe(k.vision_angle, self._on_vision, m.VisionAngle)
        node.subscribe(k.truth("sim"), self._handler("truth", "sim"), m.TruthAttitude)
        node.subscribe(k.routing("set/**"), self._on_set, m.SourceSelection)

    def _handler(self, channel: str, origin: str) -> Callable[[m.Msg, str], None]:
        return lambda msg, _k: self.on_sample(channel, origin, msg)

    def _chamber_handler(self, origin: str) -> Callable[[m.ChamberPressure, str], None]:
        def handle(msg: m.ChamberPressure, _key: str) -> None:
            self.on_sample("chamber", origin, msg)
            self.interlock.on_pressure(origin, msg)
        return handle

    def _on_vision(self, msg: m.VisionAngle, _key: str) -> None:
        problem = within_limits(msg, self.config.em)
        self.on_sample("truth", "hw", vision_to_truth(msg) if not problem else msg, problem)

    def on_sample(self, channel: str, origin: str, msg: m.Msg, problem: str | None = None) -> None:
        """Route one input sample (called from the subscriptions; public so it can be driven directly)."""
        route = self.routes[channel]
        out: list[tuple[str, m.Msg]] = []
        with self._lock:
            if origin == "hw":
                problem = within_limits(msg, self.config.em) if problem is None else problem
                if problem:
                    route.healthy_since = None
                    if route.mode == "auto" and route.selected == "hw":
                        self._switch(route, "sim", problem, msg.t)
                    return
                if route.healthy_since is None or msg.t - route.last_good_hw_t > self.config.stale_s:
                    route.healthy_since = msg.t
                route.last_good_hw_t = max(route.last_good_hw_t, msg.t)
                route.last_good_hw_rx = self.node.now()
                route.last_hw = msg
                healthy = msg.t - route.healthy_since
                if route.mode == "auto" and route.selected == "sim" and healthy >= self.config.recover_s - 1e-9:
                    self._switch(route, "hw", f"hardware healthy for {healthy:.2f} s", msg.t)
                if route.source_at(msg.t) == "hw" and route.mode != "sim":
                    route.last_hw_out_t = max(route.last_hw_out_t, msg.t)
                    if route.injecting:  # the EM flies on its own sensor again
                        route.injecting = False
                        inj = injection_for(channel, msg, active=False)
                        if inj:
                            out.append((self.node.keys.em_inject_channel(channel), inj))
                    out.append((self.node.keys.channel(channel), msg))
            else:
                silent = msg.t - route.last_good_hw_t
                if silent > self.config.stale_s and (self._lockstep or
                                                     self.node.now() - route.last_good_hw_rx > self.config.stale_s):
                    route.healthy_since = None
                    if route.mode == "auto" and route.selected == "hw":
                        why = "no hardware sample yet" if math.isinf(silent) else f"hardware silent for {silent:.2f} s"
                        self._switch(route, "sim", why, msg.t)
                if route.source_at(msg.t) == "sim" and msg.t > route.last_hw_out_t:
                    out.append((self.node.keys.channel(channel), msg))
                    inj = injection_for(channel, msg)
                    if inj:
                        route.injecting = True
                        out.append((self.node.keys.em_inject_channel(channel), inj))
        for key, msg_out in out:
            self.node.publish(key, msg_out)

    def _switch(self, route: ChannelRoute, to: Literal["hw", "sim"], reason: str, t: float) -> None:
        before, route.selected = route.selected, to
        route.previous, route.switched_at = before, t
        route.switches += 1
        self.node.count("source_switches")
        self.node.event("warning" if to == "sim" else "info", "source_switch",
                        f"{route.channel}: {before} -> {to} ({reason})", channel=route.channel,
                        selected=to, previous=before, reason=reason, t=t)
        self._announce(route, reason, t)

    def _announce(self, route: ChannelRoute, reason: str, t: float) -> None:
        self.node.publish(self.node.keys.routing(route.channel),
                          m.SourceSelection(t=t, source="sim", channel=route.channel, mode=route.mode,
                                            selected=route.selected, reason=reason))

    def _on_set(self, msg: m.SourceSelection, _key: str) -> None:
        route = self.routes.get(msg.channel)
        if route is None:
            self.node.event("warning", "routing_refused", f"no such channel {msg.channel!r}")
            return
        with self._lock:
            route.mode = msg.mode
            if msg.mode != "auto":
                route.selected, route.previous = msg.mode, None
            self.node.event("info", "source_mode", f"{msg.channel}: mode {msg.mode} ({msg.reason or 'operator'})",
                            channel=msg.channel, mode=msg.mode)
            self._announce(route, msg.reason or "operator", msg.t)

    def announce_all(self) -> None:
        """Publish the whole source map (periodically, so a dashboard that joins late sees it)."""
        with self._lock:
            for route in self.routes.values():
                self._announce(route, "", self.node.now())
