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

Everything that arrives is untrusted, so every number's physical range is declared here, once, as msgspec `Meta`
constraints (they show in the JSON Schema as minimum/maximum): NaN, infinities, 1e308 or a `t` in the year 2603
fail to decode like any malformed payload. Decoding is bounded (`max_bytes` per type; `MAX_DEPTH` levels of JSON
nesting where free-form content can nest, elsewhere the type's own schema; anything nested past the decoder's
recursion, an unknown field the schema would skip included, is a decode error too), and `encode` refuses
(InvalidMessage) a message that would not decode, so no node ever publishes a `null` for a number (msgspec writes
NaN and infinities as `null`) or a value beyond its range. The ranges are the rig's physical envelope with margin
(a 10 rev/s spin, a 10 mT field), not the procedure limits, which are tighter.
"""

from __future__ import annotations

import math
import re
from typing import Annotated, Any, ClassVar, Literal, Union

import msgspec
import msgspec.inspect
from msgspec import Meta

Source = Literal["hw", "sim", "vision", "replay"]
Severity = Literal["debug", "info", "warning", "error", "critical"]

# --- declared ranges ----------------------------------------------------------------------------------------------
T_MAX_S = 4102444800.0  # 2100-01-01 UTC: any later Unix time is garbage (and MCAP's uint64 ns overflow at 1.8e10 s)
RATE_MAX_DEG_S = 3600.0  # 10 rev/s: far beyond anything the levitated EM can do (its gyros saturate at 20 deg/s)
MAX_THRUSTERS = 16
MAX_DEPTH = 32  # JSON nesting: messages are at most 4 deep; the free-form dicts (event data, args) get the rest
MAX_BYTES = 1 << 16  # a payload's size limit unless its type says otherwise (a camera frame does)


def _range(lo: float, hi: float, what: str) -> Any:
    return Annotated[float, Meta(ge=lo, le=hi, description=what)]


Time = Annotated[float, Meta(ge=0.0, le=T_MAX_S, description="testbed time, s (Unix time, or sim time in fast mode)")]
FswTime = _range(-T_MAX_S, T_MAX_S, "the flight software's own clock, s (its own epoch: may be behind testbed time)")
AngleDeg = _range(-1.0e7, 1.0e7, "angle, deg (continuous: multi-turn)")
RateDegS = _range(-RATE_MAX_DEG_S, RATE_MAX_DEG_S, "rate, deg/s")
RateRadS = _range(-math.radians(RATE_MAX_DEG_S), math.radians(RATE_MAX_DEG_S), "rate, rad/s")
QuatPart = _range(-1.0001, 1.0001, "unit quaternion component (16-bit link quantisation allowed)")
Tesla = _range(-1.0e-2, 1.0e-2, "magnetic field, T")
SunMv = _range(-1.0e4, 1.0e4, "photodiode voltage, mV (ADC full scale 3300)")
TorqueNm = _range(-1.0, 1.0, "torque, N m (the thrusters make about 1e-6)")
Level = _range(0.0, 1.0, "fraction of full thrust")
Unit = _range(0.0, 1.0, "fraction")
Finite = _range(-1.0e6, 1.0e6, "a finite number")
Count = Annotated[int, Meta(ge=0)]
Face = Annotated[int, Meta(ge=0, le=5, description="face 0 +X, 1 +Y, 2 +Z, 3 -X, 4 -Y, 5 -Z")]
Name = Annotated[str, Meta(max_length=128)]
Text = Annotated[str, Meta(max_length=1 << 15)]
FreeDict = Annotated[dict[str, Any], Meta(max_length=256)]
Vec3 = tuple[float, float, float]
Quat = tuple[QuatPart, QuatPart, QuatPart, QuatPart]
Rates = tuple[RateRadS, RateRadS, RateRadS]
Levels = Annotated[list[Level], Meta(max_length=MAX_THRUSTERS)]
LAMP_DISTANCE_M = (0.2, 20.0)  # the lamp must stand outside the EM (half-diagonal 0.09 m) and inside the lab
LAMP_INTENSITY_MAX = 10.0  # times the lab LED (the Sun reads about 10x the LED's C, thesis 2.1.2)
LAMP_RATE_MAX_DEG_S = 90.0


class Msg(msgspec.Struct, kw_only=True, tag_field="type", omit_defaults=False):
    """Base of every bus message: testbed time and where the value came from."""

    max_bytes: ClassVar[int] = MAX_BYTES
    t: Time
    source: Source = "sim"


# --- truth ------------------------------------------------------------------------------------------------------


class TruthAttitude(Msg, tag="truth.attitude"):
    """The true attitude of the EM: from the rig simulation (`sim`) or the camera encoder (`vision`).

    `angle_deg` is the continuous (multi-turn) rotation about SBF-Z from the lab zero; `q` and `w` are the full
    state (from the camera only the Z rotation is known, so x/y are taken as zero there).
    """

    q: Quat
    w: Rates
    angle_deg: AngleDeg
    rate_deg_s: RateDegS


# --- sensors ----------------------------------------------------------------------------------------------------


class SunSensor(Msg, tag="sensor.sun"):
    """One photodiode sun sensor on `face` (thesis 2.1.2: V = C cos beta, in mV)."""

    face: Face
    voltage_mv: SunMv


class Gyro(Msg, tag="sensor.gyro"):
    """One single-axis MEMS gyro on `face` (ADIS16251, 2.1.3): rate about that face's outward normal."""

    face: Face
    rate_rad_s: RateRadS
    saturated: bool = False


class Magnetometer(Msg, tag="sensor.mag"):
    """The 3-axis magnetometer (HMC5843, 2.1.1) in SBF; on the rig the field is fed artificially (5.1.3)."""

    b_tesla: tuple[Tesla, Tesla, Tesla]


class VisionAngle(Msg, tag="vision.angle"):
    """The camera angle encoder's measurement. When `lost`, `angle_deg` and `rate_deg_s` are None and
    `reason` says why: the encoder never publishes a stale angle."""

    frame_index: Count
    angle_deg: AngleDeg | None
    rate_deg_s: RateDegS | None
    quality: Unit
    dots: Annotated[int, Meta(ge=0, le=1000)]
    residual_px: _range(0.0, 1.0e5, "fit residual, px") | None = None
    lost: bool = False
    reason: Text = ""
    camera_angle_deg: AngleDeg | None = None  # before the calibration's map to SBF-Z: CCW as the camera looking up sees it


class CameraFrame(Msg, tag="camera.frame"):
    """One camera image (`encoding` jpeg, png or raw-bgr8), either raw from a source or annotated by the encoder."""

    max_bytes: ClassVar[int] = 64 << 20  # a raw 8-bit BGR 4K frame in base64
    frame_index: Count
    width: Annotated[int, Meta(ge=1, le=8192)]
    height: Annotated[int, Meta(ge=1, le=8192)]
    encoding: Literal["jpeg", "png", "raw-bgr8"]
    data: bytes
    annotated: bool = False


# --- the EM's telemetry records (decoded by fsw_link from the DBC dictionary) -------------------------------------


class EmTelemetry(Msg, kw_only=True):
    """Base of the EM's telemetry messages. `t_capture` is the link's own time stamp of the cycle (s, on the clock of
    whatever captured the frames: the CAN interface live, the CAN log when one is replayed); `t` stays testbed time."""

    t_capture: float | None = None


class EmStatus(EmTelemetry, tag="em.status"):
    """FSW housekeeping: its own clock and cycle counter, mode and estimator switches, link sequence."""

    fsw_time: FswTime
    cycle: Count
    mode: Count
    estimator: Count
    flags: Count
    seq: Count = 0
    gnd_cmd_executed: Count = 0  # ground commands executed so far (fsw_link's TLM_STATUS)
    last_gnd_cmd: Count = 0  # number of the last one executed


class EmSensors(EmTelemetry, tag="em.sensors"):
    """Sensor raws as the FSW saw them and the processed sun vector (gnc_process_ss / gnc_process_gyro)."""

    fsw_time: FswTime
    ss_raw_mv: tuple[SunMv, SunMv, SunMv, SunMv, SunMv, SunMv]
    gyro_raw_rad_s: tuple[RateRadS, RateRadS, RateRadS, RateRadS, RateRadS, RateRadS]
    sun_vec: tuple[Finite, Finite, Finite]
    sun_valid: bool
    mag_tesla: tuple[Tesla, Tesla, Tesla]
    seq: Count = 0


class EmAttitude(EmTelemetry, tag="em.attitude"):
    """The FSW's attitude: TRIAD measurement and the filter's estimate (quaternions lab -> SBF, scalar last)."""

    fsw_time: FswTime
    q_meas: Quat
    q_meas_valid: bool
    q_est: Quat
    w_est: Rates
    cov_trace: _range(-1.0e12, 1.0e12, "trace of the filter covariance (a diverged filter's shows, not refused)")
    seq: Count = 0


class EmControl(EmTelemetry, tag="em.control"):
    """The control law's output: commanded attitude and rate, torque command and per-thruster commands 0..1."""

    fsw_time: FswTime
    q_cmd: Quat
    w_cmd: Rates
    torque_cmd: tuple[TorqueNm, TorqueNm, TorqueNm]
    thruster_cmd: Levels
    alloc_fault: bool = False
    seq: Count = 0


# --- commands ---------------------------------------------------------------------------------------------------


class GroundCommand(Msg, tag="cmd.ground"):
    """A time-tagged ground command, the thesis's fswcmd row (A.7.2): execution time, command, one int arg
    and four double args. `command` names an entry of the link dictionary's command enumeration."""

    t_exec: Time
    command: Annotated[str, Meta(max_length=32)]
    int_arg: Annotated[int, Meta(ge=-(1 << 31), le=(1 << 31) - 1)] = 0
    args: tuple[Finite, Finite, Finite, Finite] = (0.0, 0.0, 0.0, 0.0)
    operator: Name = ""  # who sent it, when an operator did (a hazardous one is logged with it)


class SensorInjection(Msg, tag="cmd.inject"):
    """A sensor value the testbed feeds the EM over the link, for a channel the EM lacks (5.1.2, 5.1.3).

    `channel` is `sun`, `gyro` or `mag`; `values` holds one voltage (mV), one rate (rad/s) or a field (T, 3).
    `active` False tells the EM to go back to its own sensor."""

    channel: Literal["sun", "gyro", "mag"]
    face: Face
    values: Annotated[list[Finite], Meta(max_length=3)]
    active: bool = True


class ThrusterCommand(Msg, tag="actuator.cmd"):
    """Thruster levels 0..1 of full thrust as commanded by the flight computer to its PPU."""

    levels: Levels


class ThrusterState(Msg, tag="actuator.state"):
    """What the thrusters actually do: commanded level, actual thrust fraction after the voltage rise and any
    fault, and the resulting body torque (N m, SBF)."""

    commanded: Levels
    actual: Levels
    torque: tuple[TorqueNm, TorqueNm, TorqueNm]


class Lamp(Msg, tag="lamp.state"):
    """The lamp that stands in for the Sun: position in the lab frame (m), whether it is on, its intensity."""

    position_m: tuple[_range(-100.0, 100.0, "m"), _range(-100.0, 100.0, "m"), _range(-100.0, 100.0, "m")]
    on: bool
    intensity: _range(0.0, LAMP_INTENSITY_MAX, "times the lab LED")
    azimuth_deg: _range(-360.0, 360.0, "deg")


class LampCommand(Msg, tag="lamp.cmd"):
    """Move or switch the lamp: `mode` fixed (at `azimuth_deg`) or circle (moving at `rate_deg_s`)."""

    mode: Literal["fixed", "circle"] = "fixed"
    azimuth_deg: _range(-360.0, 360.0, "lab-frame azimuth, deg") = 0.0
    rate_deg_s: _range(-LAMP_RATE_MAX_DEG_S, LAMP_RATE_MAX_DEG_S, "speed along the circle, deg/s") = 0.0
    distance_m: _range(*LAMP_DISTANCE_M, "from the rotation axis, m") = 1.0
    on: bool = True
    intensity: _range(0.0, LAMP_INTENSITY_MAX, "times the lab LED") = 1.0


class FaultInjection(Msg, tag="fault.inject"):
    """A fault on a simulated part between `t_start` and `t_end` (None: until cleared).

    `target` is `sun/<face>`, `gyro/<face>`, `mag`, `thruster/<i>`, `camera`, `chamber` or `gauge`; `kind` one of
    dead, stuck, bias, noise, delay (sensors, and the gauge but delay), failed, weak, arc (thrusters), blackout
    (camera), leak, vent (chamber); `value` its size (bias, sigma, delay s, efficiency, arc A, leak Pa m^3/s,
    vent m^3/s)."""

    target: Annotated[str, Meta(max_length=32)]
    kind: Annotated[str, Meta(max_length=32)]
    value: Finite = 0.0
    t_start: Time = 0.0
    t_end: Time | None = None
    operator: Name = ""  # who injected it, when an operator did


class OperatorCommand(Msg, tag="operator.cmd"):
    """A command from an operator (dashboard or CLI) to the session runner: start/stop a session, start or abort a
    procedure, replay. `operator` says who sent it; every one is logged."""

    action: Name
    args: FreeDict = {}
    operator: Name = ""


# --- the chamber and the PPU (thesis 2.2.3, 5.1.4) ------------------------------------------------------------

PressurePa = _range(0.0, 2.0e5, "pressure, Pa (1 atm = 101325 Pa; 1 mbar = 100 Pa)")
PpuVolts = _range(-2000.0, 2000.0, "emitter voltage, V (the Espace PPU drives up to +-1600 V)")
PpuAmps = _range(-1.0e-2, 1.0e-2, "emitter current, A (an electrospray emits microamperes; an arc reads milliamperes)")
ThrustN = _range(-1.0e-3, 1.0e-3, "thrust, N (an electrospray thruster gives micronewtons)")
Polarity = Annotated[int, Meta(ge=-1, le=1, description="emitter polarity: +1, -1, or 0 while HV is off")]
# Pfeiffer's gauge status codes 0..6 (TPG 26x/36x `PRx` reply), by name.
GaugeStatus = Literal["ok", "underrange", "overrange", "sensor_error", "sensor_off", "no_sensor", "identification_error"]


class ChamberPressure(Msg, tag="chamber.pressure"):
    """The vacuum chamber's pressure from one gauge: `hw` a real gauge controller, `sim` the rig's chamber model.

    `status` is the gauge's own; `pressure_pa` is None when the gauge gives no reading (sensor error, off, absent),
    which the interlock treats like no reading at all."""

    gauge: Name
    status: GaugeStatus
    pressure_pa: PressurePa | None


class PpuTelemetry(Msg, tag="actuator.ppu"):
    """What the PPU feeds back for each thruster channel (thesis 2.2.3), one list entry a channel, in the EM model's
    thruster order: the applied emitter voltage and current, the polarity (alternated about once a second), whether
    the channel's high voltage is on, and the thrust estimated from the measured V and I (eq. 2.2)."""

    voltage_v: Annotated[list[PpuVolts], Meta(max_length=MAX_THRUSTERS)]
    current_a: Annotated[list[PpuAmps], Meta(max_length=MAX_THRUSTERS)]
    polarity: Annotated[list[Polarity], Meta(max_length=MAX_THRUSTERS)]
    hv_enabled: Annotated[list[bool], Meta(max_length=MAX_THRUSTERS)]
    thrust_est_n: Annotated[list[ThrustN], Meta(max_length=MAX_THRUSTERS)]


class PpuCommand(Msg, tag="actuator.ppu.cmd"):
    """Switch the PPU's high voltage on or off (every channel). HV on is hazardous: it passes the interlock only."""

    hv_on: bool
    operator: Name = ""


class Interlock(Msg, tag="chamber.interlock"):
    """The thrust interlock: `permit` is True only while the chamber pressure is fresh and below `limit_pa`, or an
    operator override is in force (`override_by` names who). Without a fresh permit every gate stays closed: no
    thruster level above 0 and no HV on leaves the testbed."""

    permit: bool
    reason: Text
    limit_pa: PressurePa
    pressure_pa: PressurePa | None = None
    override: bool = False
    override_by: Name = ""


# --- session, health, routing, clock ----------------------------------------------------------------------------


class SessionEvent(Msg, tag="session.event"):
    """Something worth a line in the log: a fault, a source switch, a decode error, a procedure step, a verdict."""

    max_bytes: ClassVar[int] = 1 << 20
    severity: Severity
    node: Name
    kind: Name
    text: Text
    data: FreeDict = {}


class ProcedureStatus(Msg, tag="session.procedure"):
    """Where a running procedure is: its step, state (running, passed, failed, aborted) and verdict."""

    procedure: Name
    step: Name
    state: Name
    verdict: Name | None = None
    params: FreeDict = {}
    detail: Text = ""


class NodeHealth(Msg, tag="node.health"):
    """A node's heartbeat: who it is and its counters (messages in/out, decode errors, loop overruns, and its
    own such as link statistics)."""

    node: Name
    pid: Count
    host: Name
    uptime_s: _range(0.0, T_MAX_S, "s")
    counters: Annotated[dict[Name, _range(-1.0e15, 1.0e15, "a counter")], Meta(max_length=512)]


class SourceSelection(Msg, tag="routing.selection"):
    """The sensor-source map entry of one channel: the configured mode (hw, sim, auto) and the source in use."""

    channel: Annotated[str, Meta(max_length=16)]
    mode: Literal["hw", "sim", "auto"]
    selected: Literal["hw", "sim"]
    reason: Text = ""


class Clock(Msg, tag="clock"):
    """The published testbed time in fast mode (the master advances it; every participant follows)."""

    step: Count
    mode: Literal["fast", "realtime"] = "fast"
    phase: int = 1  # 0: only the commanders (procedures) run at `t`; 1: then everyone (the EM reads their commands)


class ClockRequest(Msg, tag="clock.request"):
    """A fast-mode participant telling the clock master it needs nothing before `t_next` (a time-advance request)."""

    node: Name
    t_next: Time
    phase: Annotated[int, Meta(ge=0, le=16)] = 1  # 0: a commander, run before the others at an instant they share (bridge/clock.py)
    # per key, the messages the ledgers count that this node had put when it asked (bridge/clock.py)
    published: Annotated[dict[str, Count], Meta(max_length=4096)] | None = None


class ClockReport(Msg, tag="clock.report"):
    """A fast-mode node's delivery ledger, the answer to the clock master's query (bridge/clock.py).

    `published`: per key, how many messages this node has put. `handled`: per key and publisher, the sequence number
    of the last message this node's subscriptions have finished handling (everything its handlers published in
    turn is already in `published`). `subscriptions`: the key expressions it handles. `t_next`: a participant's
    latest time-advance request (None for a node that only follows the clock)."""

    max_bytes: ClassVar[int] = 1 << 20
    node: Name
    instance: Name = ""
    published: Annotated[dict[str, Count], Meta(max_length=4096)] = {}
    handled: Annotated[dict[str, dict[str, Count]], Meta(max_length=4096)] = {}
    subscriptions: Annotated[list[str], Meta(max_length=4096)] = []
    participant: bool = False
    phase: Annotated[int, Meta(ge=0, le=16)] = 1
    t_next: Time | None = None


MESSAGE_TYPES: tuple[type[Msg], ...] = (
    TruthAttitude, SunSensor, Gyro, Magnetometer, VisionAngle, CameraFrame,
    EmStatus, EmSensors, EmAttitude, EmControl,
    GroundCommand, SensorInjection, ThrusterCommand, ThrusterState, Lamp, LampCommand, FaultInjection,
    ChamberPressure, PpuTelemetry, PpuCommand, Interlock,
    OperatorCommand, SessionEvent, ProcedureStatus, NodeHealth, SourceSelection, Clock, ClockRequest, ClockReport,
)
AnyMsg = Union[MESSAGE_TYPES]  # type: ignore[valid-type]

_encoder = msgspec.json.Encoder()
_decoders: dict[type | None, msgspec.json.Decoder] = {}  # built on first use: a node pays for the types it uses
DecodeError = msgspec.ValidationError, msgspec.DecodeError
_ANY_MAX_BYTES = max(t.max_bytes for t in MESSAGE_TYPES)
_STRING = re.compile(rb'"(?:[^"\\]|\\.)*"')
_BRACKET = re.compile(rb"[\[\]{}]")


class InvalidMessage(ValueError):
    """A message that must not go on the bus (a value beyond its declared range, a NaN): `encode` refuses it."""


def _decoder(msg_type: type[Msg] | None) -> msgspec.json.Decoder:
    dec = _decoders.get(msg_type)
    if dec is None:
        dec = _decoders[msg_type] = msgspec.json.Decoder(AnyMsg if msg_type is None else msg_type)
    return dec


def _free_fields(msg_type: type[Msg]) -> tuple[str, ...]:
    """The fields of free-form (Any) content, which msgspec's constraints cannot see into."""
    return tuple(f.name for f in msgspec.inspect.type_info(msg_type).fields
                 if isinstance(_bare(f.type), msgspec.inspect.AnyType)
                 or isinstance(_bare(getattr(_bare(f.type), "value_type", None)), msgspec.inspect.AnyType))


def _bare(t: Any) -> Any:
    return t.type if isinstance(t, msgspec.inspect.Metadata) else t


_FREE: dict[type, tuple[str, ...]] = {}  # by type, on its first use (not at import: a node's start pays it)


def _free(msg_type: type[Msg]) -> tuple[str, ...]:
    free = _FREE.get(msg_type)
    if free is None:
        free = _FREE[msg_type] = _free_fields(msg_type)
    return free


def _check_tree(value: Any, where: str, depth: int = 1) -> None:
    """Free-form content: only finite numbers, at most MAX_DEPTH deep."""
    if depth > MAX_DEPTH:
        raise InvalidMessage(f"{where}: nested deeper than {MAX_DEPTH}")
    if isinstance(value, float):
        if not math.isfinite(value):
            raise InvalidMessage(f"{where}: {value} is not a finite number")
    elif isinstance(value, dict):
        for k, v in value.items():
            _check_tree(v, f"{where}.{k}", depth + 1)
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _check_tree(v, f"{where}[{i}]", depth + 1)


def encode(msg: Msg) -> bytes:
    """The wire form of a message: compact JSON carrying its `type` tag.

    Raises InvalidMessage for a message that would not decode (a number beyond its declared range, NaN or an
    infinity, which msgspec would write as `null`), so what a node publishes always passes every receiver's check."""
    for name in _free(type(msg)):
        _check_tree(getattr(msg, name), name)
    data = _encoder.encode(msg)
    try:
        _decoder(type(msg)).decode(data)
    except DecodeError as exc:
        raise InvalidMessage(f"{type(msg).__name__}: {exc}") from None
    return data


def _check_bounds(data: bytes, limit: int, free_form: bool) -> None:
    """Size, and (only where free-form content can nest without bound) depth: a typed decode of a type with no
    free-form field follows its schema, which refuses a deeper payload at its first extra bracket."""
    if len(data) > limit:
        raise msgspec.DecodeError(f"payload of {len(data)} bytes exceeds the {limit}-byte limit")
    if not free_form or data.count(b"[") + data.count(b"{") <= MAX_DEPTH:  # cheap: this shallow cannot nest too deep
        return
    depth = 0
    for bracket in _BRACKET.findall(_STRING.sub(b'""', data)):
        depth += 1 if bracket in b"[{" else -1
        if depth > MAX_DEPTH:
            raise msgspec.DecodeError(f"JSON nested deeper than {MAX_DEPTH} levels")


def decode(data: bytes | memoryview, msg_type: type[Msg] | None = None) -> Msg:
    """Decode and validate a payload; raises msgspec.ValidationError/DecodeError (see DecodeError) on mismatch,
    on a value beyond its declared range, on a payload nested deeper than MAX_DEPTH or larger than its type's
    `max_bytes`. With `msg_type` None any testbed message is accepted."""
    data = bytes(data)
    if msg_type is None:
        _check_bounds(data, _ANY_MAX_BYTES, True)
    else:
        _check_bounds(data, msg_type.max_bytes, bool(_free(msg_type)))
    try:
        msg = _decoder(msg_type).decode(data)
    except RecursionError:  # an unknown field nested past the decoder's recursion limit (typed: not scanned above)
        raise msgspec.DecodeError("JSON nested too deep to decode") from None
    if msg_type is None and len(data) > msg.max_bytes:
        raise msgspec.DecodeError(f"{type(msg).__name__} payload of {len(data)} bytes exceeds {msg.max_bytes}")
    return msg


def bounds(msg_type: type[Msg], field: str) -> tuple[float | None, float | None]:
    """The declared (ge, le) range of a numeric field, for callers that must say it (a form, a refusal)."""
    for f in msgspec.inspect.type_info(msg_type).fields:
        if f.name == field:
            t = _bare(f.type)
            return getattr(t, "ge", None), getattr(t, "le", None)
    raise KeyError(field)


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


def to_builtins(msg: Msg) -> dict[str, Any]:
    """A plain dict of the message (bytes as base64), as `hil echo --json` prints it."""
    return msgspec.to_builtins(msg)
