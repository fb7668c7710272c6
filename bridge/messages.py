"""Every message type of the testbed, defined once.

One msgspec Struct per type serves the Zenoh payload (JSON), the MCAP channel schema (JSON Schema generated
from the same definition) and the dashboard. JSON rather than a binary codec because the recorder, `hil echo`,
Foxglove and a person reading the bus all read it directly; msgspec makes it fast enough (see bench/bridge.py).

Conventions (thesis 3.1.1): quaternions are scalar last, rotating the lab frame (the thesis's ECI) into the
spacecraft body frame SBF; body rates in rad/s in SBF; faces 0 +X, 1 +Y, 2 +Z, 3 -X, 4 -Y, 5 -Z. Units are SI
unless the field name says otherwise (`angle_deg`, `voltage_mv`). Every message carries testbed time `t` (s) and
its `source`: `hw` (the EM or a real device), `sim` (the truth simulator), `vision` (the camera encoder) or
`replay` (a recorded session played back).

Every struct is tagged (the JSON object carries `"type": "<tag>"`), so one decoder reads any message without
knowing its key, and a payload whose type does not match what a subscriber expects is rejected, not misread.
"""

from __future__ import annotations

from typing import Any, Literal, Union

import msgspec

Source = Literal["hw", "sim", "vision", "replay"]
Severity = Literal["debug", "info", "warning", "error", "critical"]
Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


class Msg(msgspec.Struct, kw_only=True, tag_field="type", omit_defaults=False):
    """Base of every bus message: testbed time and where the value came from."""

    t: float
    source: Source = "sim"


# --- truth ------------------------------------------------------------------------------------------------------


class TruthAttitude(Msg, tag="truth.attitude"):
    """The true attitude of the EM: from the rig simulation (`sim`) or the camera encoder (`vision`).

    `angle_deg` is the continuous (multi-turn) rotation about SBF-Z from the lab zero; `q` and `w` are the full
    state (from the camera only the Z rotation is known, so x/y are taken as zero there).
    """

    q: Quat
    w: Vec3
    angle_deg: float
    rate_deg_s: float


# --- sensors ----------------------------------------------------------------------------------------------------


class SunSensor(Msg, tag="sensor.sun"):
    """One photodiode sun sensor on `face` (thesis 2.1.2: V = C cos beta, in mV)."""

    face: int
    voltage_mv: float


class Gyro(Msg, tag="sensor.gyro"):
    """One single-axis MEMS gyro on `face` (ADIS16251, 2.1.3): rate about that face's outward normal."""

    face: int
    rate_rad_s: float
    saturated: bool = False


class Magnetometer(Msg, tag="sensor.mag"):
    """The 3-axis magnetometer (HMC5843, 2.1.1) in SBF; on the rig the field is fed artificially (5.1.3)."""

    b_tesla: Vec3


class VisionAngle(Msg, tag="vision.angle"):
    """The camera angle encoder's measurement. When `lost`, `angle_deg` and `rate_deg_s` are None and
    `reason` says why: the encoder never publishes a stale angle."""

    frame_index: int
    angle_deg: float | None
    rate_deg_s: float | None
    quality: float
    dots: int
    residual_px: float | None = None
    lost: bool = False
    reason: str = ""
    camera_angle_deg: float | None = None  # before the calibration's map to SBF-Z: CCW as the camera looking up sees it


class CameraFrame(Msg, tag="camera.frame"):
    """One camera image (`encoding` jpeg, png or raw-bgr8), either raw from a source or annotated by the encoder."""

    frame_index: int
    width: int
    height: int
    encoding: str
    data: bytes
    annotated: bool = False


# --- the EM's telemetry records (decoded by fsw_link from the DBC dictionary) -------------------------------------


class EmTelemetry(Msg, kw_only=True):
    """Base of the EM's telemetry messages. `t_capture` is the link's own time stamp of the cycle (s, on the clock of
    whatever captured the frames: the CAN interface live, the CAN log when one is replayed); `t` stays testbed time."""

    t_capture: float | None = None


class EmStatus(EmTelemetry, tag="em.status"):
    """FSW housekeeping: its own clock and cycle counter, mode and estimator switches, link sequence."""

    fsw_time: float
    cycle: int
    mode: int
    estimator: int
    flags: int
    seq: int = 0
    gnd_cmd_executed: int = 0  # ground commands executed so far (fsw_link's TLM_STATUS)
    last_gnd_cmd: int = 0  # number of the last one executed


class EmSensors(EmTelemetry, tag="em.sensors"):
    """Sensor raws as the FSW saw them and the processed sun vector (gnc_process_ss / gnc_process_gyro)."""

    fsw_time: float
    ss_raw_mv: tuple[float, float, float, float, float, float]
    gyro_raw_rad_s: tuple[float, float, float, float, float, float]
    sun_vec: Vec3
    sun_valid: bool
    mag_tesla: Vec3
    seq: int = 0


class EmAttitude(EmTelemetry, tag="em.attitude"):
    """The FSW's attitude: TRIAD measurement and the filter's estimate (quaternions lab -> SBF, scalar last)."""

    fsw_time: float
    q_meas: Quat
    q_meas_valid: bool
    q_est: Quat
    w_est: Vec3
    cov_trace: float
    seq: int = 0


class EmControl(EmTelemetry, tag="em.control"):
    """The control law's output: commanded attitude and rate, torque command and per-thruster commands 0..1."""

    fsw_time: float
    q_cmd: Quat
    w_cmd: Vec3
    torque_cmd: Vec3
    thruster_cmd: list[float]
    alloc_fault: bool = False
    seq: int = 0


# --- commands ---------------------------------------------------------------------------------------------------


class GroundCommand(Msg, tag="cmd.ground"):
    """A time-tagged ground command, the thesis's fswcmd row (A.7.2): execution time, command, one int arg
    and four double args. `command` names an entry of the link dictionary's command enumeration."""

    t_exec: float
    command: str
    int_arg: int = 0
    args: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)


class SensorInjection(Msg, tag="cmd.inject"):
    """A sensor value the testbed feeds the EM over the link, for a channel the EM lacks (5.1.2, 5.1.3).

    `channel` is `sun`, `gyro` or `mag`; `values` holds one voltage (mV), one rate (rad/s) or a field (T, 3).
    `active` False tells the EM to go back to its own sensor."""

    channel: str
    face: int
    values: list[float]
    active: bool = True


class ThrusterCommand(Msg, tag="actuator.cmd"):
    """Thruster levels 0..1 of full thrust as commanded by the flight computer to its PPU."""

    levels: list[float]


class ThrusterState(Msg, tag="actuator.state"):
    """What the thrusters actually do: commanded level, actual thrust fraction after the voltage rise and any
    fault, and the resulting body torque (N m, SBF)."""

    commanded: list[float]
    actual: list[float]
    torque: Vec3


class Lamp(Msg, tag="lamp.state"):
    """The lamp that stands in for the Sun: position in the lab frame (m), whether it is on, its intensity."""

    position_m: Vec3
    on: bool
    intensity: float
    azimuth_deg: float


class LampCommand(Msg, tag="lamp.cmd"):
    """Move or switch the lamp: `mode` fixed (at `azimuth_deg`) or circle (moving at `rate_deg_s`)."""

    mode: Literal["fixed", "circle"] = "fixed"
    azimuth_deg: float = 0.0
    rate_deg_s: float = 0.0
    distance_m: float = 1.0
    on: bool = True
    intensity: float = 1.0


class FaultInjection(Msg, tag="fault.inject"):
    """A fault on a simulated part between `t_start` and `t_end` (None: until cleared).

    `target` is `sun/<face>`, `gyro/<face>`, `mag`, `thruster/<i>` or `camera`; `kind` one of dead, stuck, bias,
    noise, delay (sensors), failed, weak (thrusters), blackout (camera); `value` its size (bias, sigma, delay s,
    efficiency)."""

    target: str
    kind: str
    value: float = 0.0
    t_start: float = 0.0
    t_end: float | None = None


class OperatorCommand(Msg, tag="operator.cmd"):
    """A command from an operator (dashboard or CLI) to the session runner: start/stop a session, start or abort a
    procedure, replay. `operator` says who sent it; every one is logged."""

    action: str
    args: dict[str, Any] = {}
    operator: str = ""


# --- session, health, routing, clock ----------------------------------------------------------------------------


class SessionEvent(Msg, tag="session.event"):
    """Something worth a line in the log: a fault, a source switch, a decode error, a procedure step, a verdict."""

    severity: Severity
    node: str
    kind: str
    text: str
    data: dict[str, Any] = {}


class ProcedureStatus(Msg, tag="session.procedure"):
    """Where a running procedure is: its step, state (running, passed, failed, aborted) and verdict."""

    procedure: str
    step: str
    state: str
    verdict: str | None = None
    params: dict[str, Any] = {}
    detail: str = ""


class NodeHealth(Msg, tag="node.health"):
    """A node's heartbeat: who it is and its counters (messages in/out, decode errors, loop overruns, and its
    own such as link statistics)."""

    node: str
    pid: int
    host: str
    uptime_s: float
    counters: dict[str, float]


class SourceSelection(Msg, tag="routing.selection"):
    """The sensor-source map entry of one channel: the configured mode (hw, sim, auto) and the source in use."""

    channel: str
    mode: Literal["hw", "sim", "auto"]
    selected: Literal["hw", "sim"]
    reason: str = ""


class Clock(Msg, tag="clock"):
    """The published testbed time in fast mode (the master advances it; every participant follows)."""

    step: int
    mode: Literal["fast", "realtime"] = "fast"
    phase: int = 1  # 0: only the commanders (procedures) run at `t`; 1: then everyone (the EM reads their commands)


class ClockRequest(Msg, tag="clock.request"):
    """A fast-mode participant telling the clock master it needs nothing before `t_next` (a time-advance request)."""

    node: str
    t_next: float
    phase: int = 1  # 0: a commander, run before the others at an instant they share (bridge/clock.py)


class ClockReport(Msg, tag="clock.report"):
    """A fast-mode node's delivery ledger, the answer to the clock master's query (bridge/clock.py).

    `published`: per key, how many messages this node has put. `handled`: per key and publisher, the sequence number
    of the last message this node's subscriptions have finished handling (everything its handlers published in
    turn is already in `published`). `subscriptions`: the key expressions it handles. `t_next`: a participant's
    latest time-advance request (None for a node that only follows the clock)."""

    node: str
    instance: str = ""
    published: dict[str, int] = {}
    handled: dict[str, dict[str, int]] = {}
    subscriptions: list[str] = []
    participant: bool = False
    phase: int = 1
    t_next: float | None = None


MESSAGE_TYPES: tuple[type[Msg], ...] = (
    TruthAttitude, SunSensor, Gyro, Magnetometer, VisionAngle, CameraFrame,
    EmStatus, EmSensors, EmAttitude, EmControl,
    GroundCommand, SensorInjection, ThrusterCommand, ThrusterState, Lamp, LampCommand, FaultInjection,
    OperatorCommand, SessionEvent, ProcedureStatus, NodeHealth, SourceSelection, Clock, ClockRequest, ClockReport,
)
AnyMsg = Union[MESSAGE_TYPES]  # type: ignore[valid-type]

_encoder = msgspec.json.Encoder()
_any_decoder: msgspec.json.Decoder = msgspec.json.Decoder(AnyMsg)
_decoders: dict[type, msgspec.json.Decoder] = {}
DecodeError = msgspec.ValidationError, msgspec.DecodeError


def encode(msg: Msg) -> bytes:
    """The wire form of a message: compact JSON carrying its `type` tag."""
    return _encoder.encode(msg)


def decode(data: bytes | memoryview, msg_type: type[Msg] | None = None) -> Msg:
    """Decode and validate a payload; raises msgspec.ValidationError/DecodeError (see DecodeError) on mismatch.

    With `msg_type` None any testbed message is accepted."""
    if msg_type is None:
        return _any_decoder.decode(data)
    dec = _decoders.get(msg_type)
    if dec is None:
        dec = _decoders[msg_type] = msgspec.json.Decoder(msg_type)
    return dec.decode(data)


def type_name(msg_type: type[Msg]) -> str:
    """The schema name recorded in MCAP: `tsat.<StructName>`."""
    return f"tsat.{msg_type.__name__}"


def tag_of(msg_type: type[Msg]) -> str:
    return msg_type.__struct_config__.tag  # type: ignore[return-value]


def json_schema(msg_type: type[Msg]) -> dict[str, Any]:
    """A self-contained JSON Schema of one message type (definitions inlined under `$defs`)."""
    schema, components = msgspec.json.schema_components([msg_type], ref_template="#/$defs/{name}")
    name = msg_type.__name__
    out = dict(components[name])
    others = {k: v for k, v in components.items() if k != name}
    if others:
        out["$defs"] = others
    out["title"] = type_name(msg_type)
    out["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    return out


def by_tag(tag: str) -> type[Msg]:
    for m in MESSAGE_TYPES:
        if tag_of(m) == tag:
            return m
    raise KeyError(tag)


def to_builtins(msg: Msg) -> dict[str, Any]:
    """A plain dict of the message (bytes as base64), as `hil echo --json` prints it."""
    return msgspec.to_builtins(msg)
