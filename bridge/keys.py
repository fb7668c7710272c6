"""The key-expression scheme, in one place, with the rig id as a parameter so several rigs share one network.

Layout under `tsat/<rig>/`:

    truth/attitude                 the selected truth (camera or simulation; each sample says which)
    sensor/{sun,gyro}/<face>       the selected value of a sensor channel (what the EM and the recorder use)
    sensor/mag
    sim/...                        the truth simulator's own value of the same channel (always published)
    hw/...                         the hardware's value of the same channel (from the EM or the camera)
    vision/angle, vision/frame     the camera encoder's measurement and its annotated JPEG
    camera/frame                   raw frames from a camera source (the synthetic camera over the bus)
    em/telemetry/<record>          decoded EM telemetry records (status, sensors, attitude, control)
    em/cmd, em/inject[/<channel>]  ground commands and sensor injections to the EM (the router: one key a channel)
    actuator/thrusters[/cmd]       thruster state, and the flight computer's thruster commands to the rig
    lamp, lamp/cmd, fault          rig lamp state and commands, fault injections
    session/{event,procedure,operator}
    routing/<channel>              the sensor-source map
    health/<node>                  heartbeats
    alive/<node>/<instance>        liveliness tokens, with the testbed instance id ("-": a standalone tool)
    batch/<node>                   fast mode: one put carrying many messages, each with its own key (bridge.node)
    chamber/pressure               the selected chamber pressure (sim/ and hw/ carry each source's, routed like a sensor)
    chamber/interlock              the thrust interlock's state (permit or not, and why)
    actuator/ppu[/cmd]             the PPU's per-channel telemetry (routed: sim/ the rig's model, hw/ the EM link),
                                   and the HV on/off command
    clock, clock/request           the fast-mode clock and its time-advance requests
    clock/report/<node>            each fast-mode node's delivery ledger (queried by the clock master)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from bridge import messages as m

Origin = Literal["hw", "sim"] | None
PREFIX = "tsat"
DEFAULT_RIG = "rig1"
EM_RECORDS = ("status", "sensors", "attitude", "control")


@dataclass(frozen=True)
class Keys:
    """Key expressions of one rig."""

    rig: str = DEFAULT_RIG

    def __post_init__(self) -> None:
        if not self.rig or any(c in self.rig for c in "/*$?#"):
            raise ValueError(f"rig id {self.rig!r} must be a non-empty key chunk without / * $ ? #")

    def _k(self, *parts: object) -> str:
        return "/".join((PREFIX, self.rig, *map(str, parts)))

    @staticmethod
    def _origin(origin: Origin) -> tuple[str, ...]:
        return (origin,) if origin else ()

    @property
    def root(self) -> str:
        """`tsat/<rig>/`: what every key of this rig starts with."""
        return self._k("")

    @property
    def all(self) -> str:
        return self._k("**")

    def truth(self, origin: Origin = None) -> str:
        return self._k(*self._origin(origin), "truth", "attitude")

    def sun(self, face: int | str, origin: Origin = None) -> str:
        return self._k(*self._origin(origin), "sensor", "sun", face)

    def gyro(self, face: int | str, origin: Origin = None) -> str:
        return self._k(*self._origin(origin), "sensor", "gyro", face)

    def mag(self, origin: Origin = None) -> str:
        return self._k(*self._origin(origin), "sensor", "mag")

    def channel(self, channel: str, origin: Origin = None) -> str:
        """The key of a routed channel by name: `truth`, `mag`, `sun/<face>`, `gyro/<face>`, `ppu` or `chamber`."""
        if channel == "truth":
            return self.truth(origin)
        if channel == "ppu":
            return self.ppu(origin)
        if channel == "chamber":
            return self.pressure(origin)
        if channel == "mag":
            return self.mag(origin)
        kind, _, face = channel.partition("/")
        if kind in ("sun", "gyro") and face.isdigit():
            return self._k(*self._origin(origin), "sensor", kind, face)
        raise ValueError(f"unknown channel {channel!r}: expected truth, mag, sun/<face>, gyro/<face>, ppu or chamber")

    @property
    def vision_angle(self) -> str:
        return self._k("vision", "angle")

    @property
    def vision_frame(self) -> str:
        return self._k("vision", "frame")

    @property
    def camera_frame(self) -> str:
        return self._k("camera", "frame")

    def em_telemetry(self, record: str = "*") -> str:
        return self._k("em", "telemetry", record)

    @property
    def em_cmd(self) -> str:
        return self._k("em", "cmd")

    @property
    def em_inject(self) -> str:
        return self._k("em", "inject")

    def em_inject_channel(self, channel: str) -> str:
        """One channel's injections (`em/inject/sun/3`): each its own key, so each stream keeps its order."""
        return self._k("em", "inject", channel)

    @property
    def em_injections(self) -> str:
        """Every injection: em/inject and em/inject/<channel>."""
        return self._k("em", "inject", "**")

    @property
    def thrusters(self) -> str:
        return self._k("actuator", "thrusters")

    @property
    def thruster_cmd(self) -> str:
        return self._k("actuator", "thrusters", "cmd")

    @property
    def lamp(self) -> str:
        return self._k("lamp")

    @property
    def lamp_cmd(self) -> str:
        return self._k("lamp", "cmd")

    @property
    def fault(self) -> str:
        return self._k("fault")

    def session(self, what: str = "event") -> str:
        return self._k("session", what)

    def routing(self, channel: str = "**") -> str:
        return self._k("routing", channel)

    def chamber(self, what: str = "**") -> str:
        return self._k("chamber", what)

    def pressure(self, origin: Origin = None) -> str:
        return self._k(*self._origin(origin), "chamber", "pressure")

    @property
    def interlock(self) -> str:
        return self._k("chamber", "interlock")

    def ppu(self, origin: Origin = None) -> str:
        return self._k(*self._origin(origin), "actuator", "ppu")

    @property
    def ppu_cmd(self) -> str:
        return self._k("actuator", "ppu", "cmd")

    def health(self, node: str = "*") -> str:
        return self._k("health", node)

    def alive(self, node: str = "*", instance: str = "*") -> str:
        """A node's liveliness token: `alive/<node>/<instance>` ("-" for a standalone tool, which has none)."""
        return self._k("alive", node, instance or "-")

    def alive_parts(self, key: str) -> tuple[str, str]:
        """(node, instance) of a liveliness token's key ("" for the instance of a standalone tool's token)."""
        *_, node, instance = key.split("/")
        return node, "" if instance == "-" else instance

    def batch(self, node: str = "*") -> str:
        """Fast mode: the messages a node put in one batch (bridge.node), unpacked by every Node on receipt."""
        return self._k("batch", node)

    @property
    def clock(self) -> str:
        return self._k("clock")

    @property
    def clock_request(self) -> str:
        return self._k("clock", "request")

    def clock_report(self, node: str = "*") -> str:
        """Where a fast-mode node answers the clock master's delivery query (a Zenoh queryable)."""
        return self._k("clock", "report", node)

    @property
    def em_link_records(self) -> str:
        """Not a bus key: the ledger entry of the EM's link records (CAN or serial) in fast mode's accounting."""
        return self._k("em", "link", "records")

    def at(self, relative: str) -> str:
        """The absolute key of `relative` (a key written without `tsat/<rig>/`, as in a config file)."""
        return self._k(relative)

    def relative(self, key: str) -> str:
        """`key` without the `tsat/<rig>/` prefix (a topic name for the recorder and dashboard)."""
        return key.removeprefix(self.root)


def message_type_for(key: str) -> type[m.Msg] | None:
    """The message type a key carries by the scheme above, or None where a key may carry several."""
    parts = key.split("/")[2:]
    if parts and parts[0] in ("sim", "hw"):
        parts = parts[1:]
    table: dict[tuple[str, ...], type[m.Msg]] = {
        ("truth", "attitude"): m.TruthAttitude,
        ("sensor", "mag"): m.Magnetometer,
        ("vision", "angle"): m.VisionAngle,
        ("vision", "frame"): m.CameraFrame,
        ("camera", "frame"): m.CameraFrame,
        ("em", "telemetry", "status"): m.EmStatus,
        ("em", "telemetry", "sensors"): m.EmSensors,
        ("em", "telemetry", "attitude"): m.EmAttitude,
        ("em", "telemetry", "control"): m.EmControl,
        ("em", "cmd"): m.GroundCommand,
        ("em", "inject"): m.SensorInjection,
        ("actuator", "thrusters"): m.ThrusterState,
        ("actuator", "thrusters", "cmd"): m.ThrusterCommand,
        ("actuator", "ppu"): m.PpuTelemetry,
        ("actuator", "ppu", "cmd"): m.PpuCommand,
        ("chamber", "pressure"): m.ChamberPressure,
        ("chamber", "interlock"): m.Interlock,
        ("lamp",): m.Lamp,
        ("lamp", "cmd"): m.LampCommand,
        ("fault",): m.FaultInjection,
        ("session", "event"): m.SessionEvent,
        ("session", "procedure"): m.ProcedureStatus,
        ("session", "operator"): m.OperatorCommand,
        ("clock",): m.Clock,
        ("clock", "request"): m.ClockRequest,
    }
    t = tuple(parts)
    if t in table:
        return table[t]
    if t[:2] == ("em", "inject"):
        return m.SensorInjection
    if len(t) == 3 and t[0] == "sensor":
        return {"sun": m.SunSensor, "gyro": m.Gyro}.get(t[1])
    if len(t) == 2 and t[0] == "health":
        return m.NodeHealth
    if len(t) >= 2 and t[0] == "routing":
        return m.SourceSelection
    return None
