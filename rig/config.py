"""The rig's configuration: one TOML file, validated on load, with physically consistent defaults for the 1U EM.

Every default below is the thesis's figure where it gives one (section in the comment) and otherwise a stated
choice. A file only needs the keys it changes; unknown keys, wrong types and out-of-range values raise
``ConfigError`` naming the file and the dotted key.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from bridge.em_model import EMConfig
from bridge.tables import ConfigError, build, read_toml
from bridge.tables import param as _p
from rig.faults import Fault


@dataclass(frozen=True)
class SimConfig:
    step_s: float = _p(0.01, gt=0.0, le=0.1)         # 100 Hz, TSATsim's 10 ms step (4.1); 1 kHz works too
    mode: str = _p("testbed", choices=("testbed", "free"))  # testbed: rotation about SBF-Z only (5.1)
    seed: int = 0
    truth_rate_hz: float = _p(100.0, gt=0.0)          # truth attitude publication rate
    state_rate_hz: float = _p(10.0, gt=0.0)           # thruster and lamp state publication rate
    camera_encoding: str = _p("jpeg", choices=("jpeg", "png", "raw-bgr8"))   # synthetic frames on the bus
    # Real time: run the stepping thread SCHED_FIFO (Linux, needs root or CAP_SYS_NICE) so that other processes on
    # a lab PC cannot delay a step; off by default because it is a machine-wide decision.
    realtime_priority: bool = False


@dataclass(frozen=True)
class BodyConfig:
    mass_kg: float = _p(1.33, gt=0.0)                 # 1U CubeSat upper mass limit, design.md
    size_m: float = _p(0.10, gt=0.0)                  # 10 cm cube (4.4.3)
    # Full 3x3 inertia about the centre of mass, row-major. Empty: a uniform cube, I = m s^2 / 6 = 2.217e-3 kg m^2.
    # Choice: the thesis's 0.12 rad/s^2 per uN m (1.2.2) is inconsistent with any 1U body; this one gives 4.5e-4.
    inertia_kgm2: tuple[float, ...] = _p([], length=9)

    def problems(self) -> list[tuple[str, str]]:
        i = self.inertia()
        sym = all(abs(i[r][c] - i[c][r]) <= 1e-12 * abs(i[r][r]) for r in range(3) for c in range(3))
        minors = (i[0][0], i[0][0] * i[1][1] - i[0][1] * i[1][0],
                  i[0][0] * (i[1][1] * i[2][2] - i[1][2] * i[2][1]) - i[0][1] * (i[1][0] * i[2][2] - i[1][2] * i[2][0])
                  + i[0][2] * (i[1][0] * i[2][1] - i[1][1] * i[2][0]))
        if not sym or not all(m > 0.0 for m in minors):
            return [("inertia_kgm2", "must be a symmetric positive definite 3x3 matrix (row-major)")]
        return []

    def inertia(self) -> tuple[tuple[float, float, float], ...]:
        if self.inertia_kgm2:
            i = self.inertia_kgm2
            return ((i[0], i[1], i[2]), (i[3], i[4], i[5]), (i[6], i[7], i[8]))
        d = self.mass_kg * self.size_m ** 2 / 6.0
        return ((d, 0.0, 0.0), (0.0, d, 0.0), (0.0, 0.0, d))


@dataclass(frozen=True)
class InitialConfig:
    angle_deg: float = 0.0            # about SBF-Z; 0 with the lamp at azimuth 180 puts face 3 (-X) on the lamp (5.2.1)
    rate_deg_s: float = 0.0
    quaternion: tuple[float, ...] = _p([], length=4)  # free mode: scalar-last lab->SBF, overrides angle_deg
    omega_rad_s: tuple[float, ...] = _p([], length=3)  # free mode: body rates, overrides rate_deg_s


@dataclass(frozen=True)
class DisturbanceConfig:
    vacuum: bool = True               # control tests run in the chamber (5.1.4); False adds the air drag below
    # Air drag on a 10 cm cube spinning in room air: a quadratic term ~ rho Cd s^5 and a small skin-friction term.
    air_viscous_Nms: float = _p(2.0e-8, ge=0.0)
    air_quadratic_Nms2: float = _p(5.0e-7, ge=0.0)
    # The balance's magnet aligns SBF-Z with the vertical and damps x/y motion (5.1); acts in free mode only.
    magnetic_stiffness_Nm_rad: float = _p(2.0e-4, ge=0.0)
    magnetic_damping_Nms: float = _p(2.0e-4, ge=0.0)
    # The balance's weak restoring torque about the vertical, -k sin(angle - equilibrium) (a dipole's form): the
    # thesis gives no figure; 0 by default. `hil identify` measures it from a session (sessions/identify.py).
    yaw_stiffness_Nm_rad: float = _p(0.0, ge=0.0)
    yaw_equilibrium_deg: float = 0.0
    residual_torque_Nm: tuple[float, ...] = _p([0.0, 0.0, 0.0], length=3)  # constant, body frame
    # Random-walk torque per axis (N m / sqrt(s)): ~0.5 deg of wander over a 5 min static test.
    random_walk_Nm_per_sqrt_s: float = _p(5.0e-11, ge=0.0)


@dataclass(frozen=True)
class LampConfig:
    distance_m: float = _p(1.0, gt=0.0)        # about 1 m away in the horizontal plane, aimed at the axis (5.1.4)
    azimuth_deg: float = 180.0                 # lab frame; 180 faces -X at angle 0
    elevation_deg: float = _p(0.0, ge=-90.0, le=90.0)
    intensity: float = _p(1.0, ge=0.0)         # multiplies the sun sensors' C at ref_distance
    on: bool = True
    path_rate_deg_s: float = 0.0               # circular path for the sun-tracking procedure (5.3.4)


@dataclass(frozen=True)
class SunSensorConfig:
    rate_hz: float = _p(10.0, gt=0.0)          # choice: read by the FSW once per 10 Hz design cycle
    latency_s: float = _p(0.0, ge=0.0)
    c_mV: float = _p(42.0, gt=0.0)             # V = C cos(beta), lab LED C = 42.0 (2.1.2)
    ref_distance_m: float = _p(1.0, gt=0.0)    # distance at which C was measured; inverse square elsewhere
    ambient_bias_mV: float = _p(12.0, ge=0.0)  # ambient light and bench reflection (Fig. 2-4)
    noise_mV: float = _p(1.0, ge=0.0)          # ~1.85 deg typical error at 45 deg off normal with C = 42 (2.1.2)
    adc_bits: int = _p(10, ge=0)               # 0: no quantisation. 10 bits over 3.3 V: 3.2 mV steps, i.e.
    adc_full_scale_mV: float = _p(3300.0, gt=0.0)  # "highly quantised" with C = 42 mV (6.1.2)
    fov_half_angle_deg: float = _p(90.0, gt=0.0, le=90.0)  # TSATsim clips beta at pi/2 (4.2.2)
    # Off-normal degradation (6.1.2: unusable beyond ~30 deg): extra noise growing linearly to this at 90 deg.
    offnormal_start_deg: float = _p(30.0, ge=0.0, le=90.0)
    offnormal_noise_mV: float = _p(4.0, ge=0.0)
    # Edge reflection (5.2.3): light lost to the aluminium edge when it faces the lamp (6.2: a coating "will allow
    # more light to reach the Sun sensors"); depth at the edge normal, gaussian in angle.
    reflection_depth: float = _p(0.6, ge=0.0, le=1.0)
    reflection_width_deg: float = _p(12.0, gt=0.0)
    # Blind when spinning (6.1.2: no detection at ~45 deg/s): gain exp(-(w/w_b)^2), 0.1 at 45 deg/s. inf: off.
    motion_blind_rate_deg_s: float = _p(30.0, gt=0.0)


@dataclass(frozen=True)
class GyroConfig:
    rate_hz: float = _p(10.0, gt=0.0)               # ADIS16251 (2.1.3)
    latency_s: float = _p(0.0, ge=0.0)
    resolution_deg_s: float = _p(0.00458, ge=0.0)   # 0: no quantisation
    noise_deg_s: float = _p(0.14, ge=0.0)           # white, RMS
    bias_sigma_deg_s: float = _p(0.2, ge=0.0)       # choice: turn-on bias spread; the FSW ignores bias (6.1.2)
    bias_drift_deg_s_per_sqrt_s: float = _p(1.0e-4, ge=0.0)  # choice: in-run bias random walk


@dataclass(frozen=True)
class MagnetometerConfig:
    rate_hz: float = _p(100.0, gt=0.0)              # HMC5843 (2.1.1)
    latency_s: float = _p(0.0, ge=0.0)
    resolution_uT: float = _p(0.7, ge=0.0)
    noise_uT: float = _p(0.1, ge=0.0)               # choice: 70 dB SNR is below one resolution step at 50 uT
    # The rig feeds the "measured" field artificially along +Z SBF (5.1.3, 5.2.1). frame "lab" rotates it with the
    # body (the same thing in testbed mode, and the physical field in free mode); "sbf" holds it fixed in the body.
    field_uT: tuple[float, ...] = _p([0.0, 0.0, 50.0], length=3)
    field_frame: str = _p("lab", choices=("lab", "sbf"))


@dataclass(frozen=True)
class ChamberConfig:
    """The vacuum chamber and its gauge (rig/chamber.py has the model). The thesis gives no chamber figures
    (5.1.4 names the SPL Astrovac); these are a stated choice for a small thermal-vacuum chamber."""

    volume_m3: float = _p(0.5, gt=0.0, le=100.0)            # choice: a ~0.8 m bell jar
    pump_speed_m3_s: float = _p(0.25, gt=0.0, le=100.0)     # a 250 L/s turbomolecular pump at the chamber port
    roughing_speed_m3_s: float = _p(0.01, gt=0.0, le=100.0)  # a 36 m^3/h rotary-vane roughing pump
    crossover_pa: float = _p(10.0, gt=0.0, le=1.0e5)        # the turbo takes over below this
    base_pa: float = _p(1.0e-5, ge=0.0, le=1.0)             # the pumps' own ultimate pressure
    outgassing_pa_m3_s: float = _p(1.0e-4, ge=0.0, le=10.0)  # walls, cables and the EM after a night of pumping
    leak_pa_m3_s: float = _p(0.0, ge=0.0, le=1.0e3)         # a standing leak (a `leak` fault adds to it)
    vent_conductance_m3_s: float = _p(1.0e-3, gt=0.0, le=10.0)  # an open 1 L/s vent valve: 1 atm in ~40 min
    atmosphere_pa: float = _p(101325.0, gt=0.0, le=1.2e5)
    # "pumped": at the equilibrium base_pa + outgassing / pump speed (4.1e-4 Pa: `hil demo` may fire at once);
    # "vented": at atmosphere, pumping down from t = 0 (the roughing pump takes ~5 min to the crossover).
    start: str = _p("pumped", choices=("pumped", "vented"))
    rate_hz: float = _p(10.0, gt=0.0, le=100.0)              # gauge readings published per testbed second
    gauge: str = "sim-gauge"                                  # the gauge's name in its ChamberPressure messages
    gauge_noise: float = _p(0.02, ge=0.0, le=1.0)            # relative RMS noise of a reading
    gauge_min_pa: float = _p(5.0e-7, ge=0.0)                 # a Pfeiffer full-range gauge: 5e-9 .. 1000 mbar
    gauge_max_pa: float = _p(1.0e5, gt=0.0, le=2.0e5)

    def problems(self) -> list[tuple[str, str]]:
        return [("gauge_max_pa", "must be above gauge_min_pa")] if self.gauge_max_pa <= self.gauge_min_pa else []


@dataclass(frozen=True)
class RigConfig:
    sim: SimConfig = field(default_factory=SimConfig)
    body: BodyConfig = field(default_factory=BodyConfig)
    initial: InitialConfig = field(default_factory=InitialConfig)
    disturbances: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    lamp: LampConfig = field(default_factory=LampConfig)
    sun_sensors: SunSensorConfig = field(default_factory=SunSensorConfig)
    gyros: GyroConfig = field(default_factory=GyroConfig)
    magnetometer: MagnetometerConfig = field(default_factory=MagnetometerConfig)
    em: EMConfig = field(default_factory=EMConfig)     # the EM's build: panels, thrusters, sensor ranges
    chamber: ChamberConfig = field(default_factory=ChamberConfig)
    faults: tuple[Fault, ...] = ()          # scheduled faults, as [[faults]] tables
    # A [camera] table (even empty) turns the synthetic camera on; its keys go to rig.camera.CameraConfig.from_dict.
    camera: dict[str, Any] | None = None
    source: str = "<defaults>"

    def problems(self) -> list[tuple[str, str]]:
        n = self.em.n_thrusters
        return [(f"faults[{i}].target", f"no such thruster: {n} configured")
                for i, f in enumerate(self.faults) if f.thruster_index is not None and f.thruster_index >= n]

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "<dict>") -> RigConfig:
        return replace(build(cls, data, "", source), source=source)

    @classmethod
    def load(cls, path: str | Path | None = None) -> RigConfig:
        """Defaults, overridden by the TOML file at ``path`` if given."""
        if path is None:
            return cls()
        return cls.from_dict(read_toml(path), str(path))


__all__ = ["ConfigError", "RigConfig", "SimConfig", "BodyConfig", "InitialConfig", "DisturbanceConfig",
           "LampConfig", "SunSensorConfig", "GyroConfig", "MagnetometerConfig", "ChamberConfig"]
