"""Fault injection: what a broken sensor, thruster or camera does to what the rig publishes.

A fault names a target channel (``sun/<face>``, ``gyro/<face>``, ``mag``, ``thruster/<i>``, ``camera``: the names
of bridge.messages.FaultInjection),
a kind, a start and an end (testbed seconds; end may be inf) and one value whose meaning depends on the kind:

* sensors: ``dead`` reads zero (no photocurrent / no rate output; the FSW still reads the channel), ``stuck``
  holds the first reading taken after the start, ``bias`` adds ``value`` (the reading's unit: mV, rad/s, T per
  axis), ``noise`` adds white noise of RMS ``value``, ``delay`` adds ``value`` seconds of latency;
* thrusters: ``failed`` gives no thrust, ``weak`` scales thrust by ``value`` (0..1), ``arc`` adds ``value``
  amperes (0..5 mA) to the current the PPU reads on that channel while HV is on (a breakdown between emitter and
  extractor: current without emission, so no thrust of its own; the eq. 2.2 estimate, fooled, rises);
* camera: ``blackout`` renders black frames;
* the vacuum chamber (rig/chamber.py): ``chamber`` ``leak`` (a gas load, Pa m^3/s) and ``vent`` (a vent valve's
  conductance, m^3/s; 0: the config's), and its gauge, ``gauge`` ``dead``, ``stuck``, ``bias`` (Pa) and ``noise``
  (relative RMS).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace

import numpy as np

from bridge.em_model import PPU_MAX_CURRENT_A

SENSOR_KINDS = ("dead", "stuck", "bias", "noise", "delay")
THRUSTER_KINDS = ("failed", "weak", "arc")
ARC_MAX_A = PPU_MAX_CURRENT_A  # an arc on top of full emission still fits PpuAmps
CAMERA_KINDS = ("blackout",)
CHAMBER_KINDS = ("leak", "vent")
GAUGE_KINDS = ("dead", "stuck", "bias", "noise")
_SENSOR_TARGET = re.compile(r"^((sun|gyro)/[0-5]|mag)$")
_THRUSTER_TARGET = re.compile(r"^thruster/([0-9]+)$")


def sun_target(face: int) -> str:
    return f"sun/{face}"


def gyro_target(face: int) -> str:
    return f"gyro/{face}"


MAG_TARGET = "mag"
CAMERA_TARGET = "camera"
CHAMBER_TARGET = "chamber"
GAUGE_TARGET = "gauge"


def thruster_target(index: int) -> str:
    return f"thruster/{index}"


@dataclass(frozen=True)
class Fault:
    target: str = ""
    kind: str = ""
    start_s: float = 0.0
    end_s: float = math.inf
    value: float = 0.0

    def problems(self) -> list[tuple[str, str]]:
        """(key, message) for a fault that cannot be applied."""
        if _SENSOR_TARGET.match(self.target):
            kinds = SENSOR_KINDS
        elif _THRUSTER_TARGET.match(self.target):
            kinds = THRUSTER_KINDS
        elif self.target == CAMERA_TARGET:
            kinds = CAMERA_KINDS
        elif self.target == CHAMBER_TARGET:
            kinds = CHAMBER_KINDS
        elif self.target == GAUGE_TARGET:
            kinds = GAUGE_KINDS
        else:
            return [("target", f"unknown target {self.target!r} (sun/<face>, gyro/<face>, mag, thruster/<i>, camera, "
                               "chamber, gauge)")]
        out: list[tuple[str, str]] = []
        if self.kind not in kinds:
            out.append(("kind", f"{self.kind!r} does not apply to {self.target} (one of {', '.join(kinds)})"))
        if not self.end_s > self.start_s:
            out.append(("end_s", f"must be after start_s ({self.start_s}), got {self.end_s}"))
        if self.kind == "weak" and not 0.0 <= self.value <= 1.0:
            out.append(("value", f"weak thruster scale must be in 0..1, got {self.value}"))
        if self.kind == "arc" and not 0.0 < self.value <= ARC_MAX_A:
            out.append(("value", f"arc current must be in (0, {ARC_MAX_A}] A, got {self.value}"))
        if self.kind in ("noise", "delay", "leak", "vent") and not self.value >= 0.0:
            out.append(("value", f"{self.kind} must be >= 0, got {self.value}"))
        return out

    @property
    def thruster_index(self) -> int | None:
        m = _THRUSTER_TARGET.match(self.target)
        return int(m.group(1)) if m else None

    def active(self, t: float) -> bool:
        return self.start_s <= t < self.end_s


Reading = float | tuple[float, ...]


class FaultBook:
    """The faults in force; the sensor and actuator models ask it what their output becomes."""

    def __init__(self, rng: np.random.Generator, faults: tuple[Fault, ...] = ()):
        self._rng = rng
        self._by_target: dict[str, list[int]] = {}
        self._faults: list[Fault] = []
        self._stuck: dict[int, Reading] = {}
        self._started: set[int] = set()
        self._ended: set[int] = set()
        for f in faults:
            self.add(f)

    def add(self, fault: Fault) -> None:
        """Schedule a fault; raises ValueError if it cannot be applied (the node counts and records that)."""
        problems = fault.problems()
        if problems:
            raise ValueError("; ".join(f"{k}: {m}" for k, m in problems))
        self._by_target.setdefault(fault.target, []).append(len(self._faults))
        self._faults.append(fault)

    def clear(self, target: str, t: float) -> None:
        """End every fault on ``target`` at ``t``; one not yet started never starts."""
        for i in self._by_target.get(target, ()):
            f = self._faults[i]
            if f.end_s > t:
                self._faults[i] = replace(f, end_s=max(t, f.start_s))

    def transitions(self, t: float) -> list[tuple[Fault, str]]:
        """Faults that started or ended by time ``t`` since the last call, as (fault, "start" | "end")."""
        out: list[tuple[Fault, str]] = []
        for i, f in enumerate(self._faults):
            if i not in self._started and t >= f.start_s and t < f.end_s:
                self._started.add(i)
                out.append((f, "start"))
            if i in self._started and i not in self._ended and t >= f.end_s:
                self._ended.add(i)
                out.append((f, "end"))
        return out

    def sensor(self, target: str, t: float, value: Reading) -> tuple[Reading, float]:
        """The reading a faulty sensor gives instead of ``value`` at sample time ``t``, and its extra latency."""
        idx = self._by_target.get(target)
        if not idx:
            return value, 0.0
        delay = 0.0
        for i in idx:
            f = self._faults[i]
            if not f.active(t):
                continue
            if f.kind == "dead":
                value = _map(value, lambda _v: 0.0)
            elif f.kind == "stuck":
                value = self._stuck.setdefault(i, value)
            elif f.kind == "bias":
                value = _map(value, lambda v: v + f.value)
            elif f.kind == "noise":
                value = _map(value, lambda v: v + f.value * float(self._rng.standard_normal()))
            elif f.kind == "delay":
                delay += f.value
        return value, delay

    def thrust_scale(self, index: int, t: float) -> float:
        scale = 1.0
        for i in self._by_target.get(thruster_target(index), ()):
            f = self._faults[i]
            if f.active(t) and f.kind != "arc":
                scale *= 0.0 if f.kind == "failed" else f.value
        return scale

    def arc_current(self, index: int, t: float) -> float:
        """Extra current (A) the arcs in force on thruster ``index`` draw at ``t``."""
        return sum(self._faults[i].value for i in self._by_target.get(thruster_target(index), ())
                   if self._faults[i].kind == "arc" and self._faults[i].active(t))

    def dead(self, target: str, t: float) -> bool:
        """Whether a `dead` fault silences ``target`` at ``t``."""
        return any(self._faults[i].kind == "dead" and self._faults[i].active(t) for i in self._by_target.get(target, ()))

    def active(self, target: str, t: float) -> list[Fault]:
        """The faults on ``target`` in force at ``t`` (for models that apply their own kinds: the chamber)."""
        return [self._faults[i] for i in self._by_target.get(target, ()) if self._faults[i].active(t)]

    def camera_blackout(self, t: float) -> bool:
        return any(self._faults[i].active(t) for i in self._by_target.get(CAMERA_TARGET, ()))


def _map(value: Reading, fn) -> Reading:
    if isinstance(value, tuple):
        return tuple(fn(v) for v in value)
    return fn(value)
