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
"""
from __future__ import annotations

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


@dataclass(frozen=True)
class ThrusterConfig:
    position_m: tuple[float, ...] = param([0.05, 0.0, 0.0], length=3)   # from the centre of mass, body frame
    direction: tuple[float, ...] = param([0.0, 1.0, 0.0], length=3)    # force on the body (normalised)
    max_thrust_N: float = param(20.0e-6, gt=0.0)               # ~20 uN per pair: 1 uN m at 5 cm (1.2.2, 2.2)
    efficiency: float = param(1.0, ge=0.0, le=1.0)             # relative to max_thrust_N (phi/phi_nominal)
    misalignment_deg: tuple[float, ...] = param([0.0, 0.0, 0.0], length=3)  # rotation vector applied to direction
    tau_s: float = param(0.15, gt=0.0)  # first-order PPU voltage rise: 10-90 % in 0.33 s, "several hundred ms" (2.2.4)

    def problems(self) -> list[tuple[str, str]]:
        return [] if any(self.direction) else [("direction", "must be a non-zero vector")]


@dataclass(frozen=True)
class ThrustersConfig:
    command_bits: int = param(16, ge=1)            # 16-bit PPU command resolution (2.2.3)
    units: tuple[ThrusterConfig, ...] = field(default_factory=lambda: (
        ThrusterConfig(direction=(0.0, 1.0, 0.0)), ThrusterConfig(direction=(0.0, -1.0, 0.0))))

    def problems(self) -> list[tuple[str, str]]:
        return [] if self.units else [("units", "the EM needs at least one thruster")]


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
