"""The one model of the engineering model's build: its faces, which panels carry sensors and where each panel
sits, its thrusters (count, geometry, strength, rise), and its sensors' ranges. Every part of the testbed reads it
from here: the rig simulates it, the router judges hardware samples against its ranges and routes its fitted faces,
the session manager and the procedures stop every one of its thrusters on an abort, the dashboard draws it.

It is the `[em]` table of a rig config (rig/README.md); `EMConfig.load(path)` reads it alone, for the nodes that
need the model and not the simulator.

Thesis 3.1.1 numbers the faces 0 +X, 1 +Y, 2 +Z, 3 -X, 4 -Y, 5 -Z, and every per-face component (sun sensor,
gyro) is indexed by face. The EM differs from flight in two ways that the FSW and the link must know about:

* 5.1.2: only the panels on faces 2, 3 and 4 (+Z, -X, -Y) carry a sun sensor and a gyro.
* 5.1.3: "panel 0 was swapped with panel 3 due to inadequate cable and harness length".

Choice (the thesis contradicts itself in 5.1.3, saying both "Sun sensor 3 ... on face 0" and "Sun sensor 3 looks in
the negative SBF-X direction"): a *panel* is a harness channel on the flight computer, a *face* is where the panel
physically is. ``panel_to_face[p]`` is the face whose light/rate channel ``p`` reads. The default EM map swaps 0 and
3, so harness channel 0 reads the -X panel and channel 3 reads the +X face (which has no sensors). The FSW's own
remap ("Sun sensor 3 looks in -X") is then exactly ``face_of_panel``; the simulator always publishes per face.
Sensors the EM lacks are still simulated so the bridge can inject them.

Thrusters (Fig. 3-2, 1.2.2, 2.2): the testbed configuration has two on the +X face, 5 cm from the axis, at the
height of the centre of mass (so they torque about Z only), thruster 0 pushing +Y (+Z torque), thruster 1 -Y.

The PPU (2.2.3, 2.2.4): each thruster's I-V characteristic is a lookup table (|V| -> current, linear between
points, flat at 0 below the 700-800 V startup), and eq. 2.2, F = phi I sqrt(2 |V| / (q/m)), gives the thrust of a
measured V and I. The PPU interface (end of 2.2.3) turns a command, a fraction of `max_thrust_N`, into the voltage
at which eq. 2.2 on the curve gives that thrust (`voltage_for`), so the curve must reach `max_thrust_N` within the
PPU's `max_voltage_v`; the loader refuses one that does not. `efficiency` stays what it was: the real thruster's
thrust relative to that nominal figure (a degraded emitter draws the same current and gives less thrust, which
the thrust estimate, using the nominal phi, does not see).
Choices (the thesis gives no curve): the default curve is flat to 750 V and rises to 380 uA at 1600 V, like the
efficient Boro-45 shape of Fig. 2-14; q/m is EMI-BF4's pure EMI+ ion regime (2.2.2), 96485 C/mol / 0.11117 kg/mol
= 8.68e5 C/kg; phi = 0.9, under the ideal 0.95 (2.2.4). Full thrust is then 20.8 uN at 1600 V, over the 20 uN.
"""
from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bridge.tables import build, param, read_toml

FACE_NAMES: tuple[str, ...] = ("+X", "+Y", "+Z", "-X", "-Y", "-Z")
FACE_NORMALS: tuple[tuple[float, float, float], ...] = (
    (1.0, 0.0, 0.0),
    (0.0, 1.0, 0.0),
    (0.0, 0.0, 1.0),
    (-1.0, 0.0, 0.0),
    (0.0, -1.0, 0.0),
    (0.0, 0.0, -1.0),
)
N_FACES = 6
PPU_MAX_VOLTAGE_V = 2000.0  # the bounds of bridge.messages.PpuVolts / PpuAmps: what the PPU telemetry can carry
PPU_MAX_CURRENT_A = 5.0e-3  # half PpuAmps' range, so an arc spike on top still reads


@dataclass(frozen=True)
class ThrusterConfig:
    position_m: tuple[float, ...] = param([0.05, 0.0, 0.0], length=3)   # from the centre of mass, body frame
    direction: tuple[float, ...] = param([0.0, 1.0, 0.0], length=3)    # force on the body (normalised)
    max_thrust_N: float = param(20.0e-6, gt=0.0)               # ~20 uN per pair: 1 uN m at 5 cm (1.2.2, 2.2)
    efficiency: float = param(1.0, ge=0.0, le=1.0)             # relative to max_thrust_N (phi/phi_nominal)
    misalignment_deg: tuple[float, ...] = param([0.0, 0.0, 0.0], length=3)  # rotation vector applied to direction
    tau_s: float = param(0.15, gt=0.0)  # first-order PPU voltage rise: 10-90 % in 0.33 s, "several hundred ms" (2.2.4)
    # The I-V characteristic (2.2.4, Fig. 2-14): |V| points (V, rising from 0) and the current drawn at each (A).
    iv_voltage_v: tuple[float, ...] = param([0.0, 750.0, 1000.0, 1300.0, 1600.0])
    iv_current_a: tuple[float, ...] = param([0.0, 0.0, 60.0e-6, 200.0e-6, 380.0e-6])
    phi: float = param(0.9, ge=0.0, le=1.0)                    # eq. 2.2's efficiency; 0.95 at best (2.2.4)
    q_over_m_C_kg: float = param(8.68e5, gt=0.0)               # EMI-BF4, pure EMI+ ions (2.2.2)

    def problems(self) -> list[tuple[str, str]]:
        out = [] if any(self.direction) else [("direction", "must be a non-zero vector")]
        v, i = self.iv_voltage_v, self.iv_current_a
        if len(v) < 2 or len(v) != len(i):
            return out + [("iv_current_a", f"needs one current per voltage, at least 2 points ({len(v)} voltages, "
                                           f"{len(i)} currents)")]
        if v[0] != 0.0 or any(b <= a for a, b in zip(v, v[1:])):
            out.append(("iv_voltage_v", f"must start at 0 and rise strictly, got {list(v)}"))
        if i[0] != 0.0 or any(b < a for a, b in zip(i, i[1:])) or i[-1] > PPU_MAX_CURRENT_A:
            out.append(("iv_current_a", f"must start at 0, never fall, and stay within {PPU_MAX_CURRENT_A} A, "
                                        f"got {list(i)}"))
        return out

    def current_a(self, voltage_v: float) -> float:
        """The current drawn at the applied voltage (either polarity): the I-V table, linear between its points,
        held at its last point beyond it."""
        v, i, a = self.iv_voltage_v, self.iv_current_a, abs(voltage_v)
        k = bisect_right(v, a)
        if k >= len(v):
            return i[-1]
        return i[k - 1] + (i[k] - i[k - 1]) * (a - v[k - 1]) / (v[k] - v[k - 1])

    def thrust_n(self, voltage_v: float, current_a: float) -> float:
        """Eq. 2.2: F = phi I sqrt(2 |V| / (q/m)), the thrust of a measured voltage and current."""
        return self.phi * abs(current_a) * math.sqrt(2.0 * abs(voltage_v) / self.q_over_m_C_kg)

    def voltage_for(self, fraction: float, max_voltage_v: float) -> float:
        """The PPU interface (2.2.3): the voltage at which the I-V curve and eq. 2.2 give `fraction` of
        max_thrust_N (0 V for 0). On the curve's segment where that thrust lies, with x = sqrt(V) and the current
        i0 + s (V - v0), eq. 2.2 is the cubic c (s x^3 + (i0 - s v0) x), increasing and convex: Newton's method
        from the segment's top converges from above, in a few steps."""
        want = min(1.0, max(0.0, fraction)) * self.max_thrust_N
        if want <= 0.0:
            return 0.0
        v, i = self.iv_voltage_v, self.iv_current_a
        c = self.phi * math.sqrt(2.0 / self.q_over_m_C_kg)
        k = next((k for k in range(1, len(v)) if c * i[k] * math.sqrt(v[k]) >= want), len(v))
        if k == len(v):        # beyond the table the current holds: F = c i_last sqrt(V)
            return min(max_voltage_v, (want / (c * i[-1])) ** 2)
        s = (i[k] - i[k - 1]) / (v[k] - v[k - 1])
        a, b = c * s, c * (i[k - 1] - s * v[k - 1])
        x = math.sqrt(v[k])
        for _ in range(60):
            step = (a * x ** 3 + b * x - want) / (3.0 * a * x * x + b)
            x -= step
            if step <= 1e-13 * x:
                break
        return min(max_voltage_v, x * x)


@dataclass(frozen=True)
class ThrustersConfig:
    command_bits: int = param(16, ge=1)            # 16-bit PPU command resolution (2.2.3)
    units: tuple[ThrusterConfig, ...] = field(default_factory=lambda: (
        ThrusterConfig(direction=(0.0, 1.0, 0.0)), ThrusterConfig(direction=(0.0, -1.0, 0.0))))
    max_voltage_v: float = param(1600.0, gt=0.0, le=PPU_MAX_VOLTAGE_V)  # the Espace PPU's +-1600 V (2.2.3)
    # Polarity alternation (2.2.3: "on the order of 1 Hz"): reversals per second, the first at polarity_phase_s.
    polarity_hz: float = param(1.0, gt=0.0, le=50.0)
    polarity_phase_s: float = param(0.25, ge=0.0)   # choice: off the 10 Hz and 2 Hz sample instants
    # A reversal swings the emitter through 0 V: |V| recovers as 1 - exp(-s / reversal_tau_s). The thesis gives no
    # figure; 10 ms (the polarity board switches, the command path's rise is tau_s) dips the emission ~6 ms a
    # reversal. The torque model keeps the thrust-fraction lag: the dip is in the PPU telemetry (rig/README.md).
    reversal_tau_s: float = param(0.01, gt=0.0)
    # Choice: the PPU powers up with HV on, so the all-simulated testbed flies as it always did; a real run and
    # every abort switch it with PpuCommand.
    hv_on_at_start: bool = True

    def problems(self) -> list[tuple[str, str]]:
        if not self.units:
            return [("units", "the EM needs at least one thruster")]
        out = []
        for n, u in enumerate(self.units):
            full = u.thrust_n(self.max_voltage_v, u.current_a(self.max_voltage_v))
            if full < u.max_thrust_N:
                out.append((f"units[{n}].iv_current_a", f"the I-V curve gives {full * 1e6:.2f} uN at "
                            f"{self.max_voltage_v:g} V (eq. 2.2, phi {u.phi}, q/m {u.q_over_m_C_kg:g}), under "
                            f"max_thrust_N {u.max_thrust_N * 1e6:.2f} uN"))
        return out


@dataclass(frozen=True)
class EMConfig:
    """The EM's build: sensor panels, harness map, thrusters and sensor ranges."""

    panel_to_face: tuple[int, ...] = param([3, 1, 2, 0, 4, 5], length=N_FACES)
    fitted_faces: tuple[int, ...] = param([2, 3, 4])
    thrusters: ThrustersConfig = field(default_factory=ThrustersConfig)
    gyro_range_deg_s: float = param(20.0, gt=0.0)   # ADIS16251 (2.1.3): beyond it a gyro saturates
    mag_range_uT: float = param(400.0, gt=0.0)      # HMC5843 (2.1.1)
    # Choice: a plausible sun-sensor reading tops out here, well above the 400 mV of the full Sun (2.1.2); a
    # hardware sample beyond it is a broken channel, never fed to the FSW.
    sun_max_mV: float = param(1000.0, gt=0.0)

    def problems(self) -> list[tuple[str, str]]:
        """(key, message) for every inconsistency; the config loader turns them into errors naming the file."""
        out: list[tuple[str, str]] = []
        if sorted(self.panel_to_face) != list(range(N_FACES)):
            out.append(("panel_to_face", f"must be a permutation of 0..5, got {list(self.panel_to_face)}"))
        bad = [f for f in self.fitted_faces if not 0 <= f < N_FACES]
        if bad or len(set(self.fitted_faces)) != len(self.fitted_faces):
            out.append(("fitted_faces", f"must be distinct faces in 0..5, got {list(self.fitted_faces)}"))
        return out

    @classmethod
    def from_dict(cls, table: dict[str, Any], source: str = "<dict>", prefix: str = "em") -> EMConfig:
        return build(cls, table, prefix, source)

    @classmethod
    def load(cls, path: str | Path | None = None) -> EMConfig:
        """The defaults, overridden by the `[em]` table of the rig config at `path` (its other tables are the
        simulator's business and are not looked at here)."""
        if path is None:
            return cls()
        table = read_toml(path).get("em", {})
        return cls.from_dict(table, str(path))

    @property
    def n_thrusters(self) -> int:
        return len(self.thrusters.units)

    def face_of_panel(self, panel: int) -> int:
        return self.panel_to_face[panel]

    def panel_of_face(self, face: int) -> int:
        return self.panel_to_face.index(face)

    def is_fitted(self, face: int) -> bool:
        return face in self.fitted_faces

    @property
    def missing_faces(self) -> tuple[int, ...]:
        """Faces whose sun sensor and gyro exist only in simulation (the bridge supplies them to the EM)."""
        return tuple(f for f in range(N_FACES) if f not in self.fitted_faces)
