"""The EM's flight computer around tsat_gnc: its sensor registers, its own clock, its link records.

Transport-free, so the same object runs behind the bridge (rig/em/node.py) and directly on a TruthSim
(rig/em/sim_loop.py). Its PPU is the rig's own thruster model (rig/thrusters.py) on the EM model's thrusters, fed
the FSW's commands and switched by CMD_PPU; its feedback goes out as TLM_PPU each cycle, as the Espace PPU's does
through the flight computer (2.2.3). Sensor values are face-indexed (3.1.1), as the rig publishes them and the link
injects them; the EM's harness swap of panels 0 and 3 (5.1.3) is the rig's business (bridge/em_model.py), since the
FSW's own remap turns harness channels back into faces.
"""
from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from bridge.em_model import N_FACES, EMConfig
from rig.faults import Fault, FaultBook
from rig.thrusters import ThrusterBank

from .fsw import tsat_gnc
from .fswparam import FswParam
from .guidance import CommandTable, GroundCommand, check_command
from .state import FswState

FlightCode = Callable[[FswState, FswParam, CommandTable], list[GroundCommand]]  # tsat_gnc or CFlight.tsat_gnc

TLM_RECORDS = ("TLM_STATUS", "TLM_SENSORS", "TLM_MEASUREMENT", "TLM_ESTIMATE", "TLM_GUIDANCE", "TLM_CONTROL",
               "TLM_PPU")
N_THR_TLM = 8  # thr_cmd[8] of fswstate (A.8)
N_PPU_TLM = 6  # the Espace PPU's six command channels (2.2.3), TLM_PPU in tsat.dbc
FAULT_THRUST_ALLOC = 1  # TLM_STATUS fault bit (tsat.dbc)


@dataclass(frozen=True)
class EmClock:
    """The flight computer's oscillator: local = offset_s + (1 + drift) * testbed time.

    A real EM boots at an arbitrary moment and its crystal runs off by tens of ppm; the link estimates both.
    """
    offset_s: float = 0.0
    drift: float = 0.0

    def local(self, t_testbed: float) -> float:
        return self.offset_s + (1.0 + self.drift) * t_testbed

    def testbed(self, t_local: float) -> float:
        return (t_local - self.offset_s) / (1.0 + self.drift)


class SensorLatch:
    """The sensor registers the FSW reads at the start of a cycle: for each fitted sensor the newest reading sampled
    before the cycle instant, unless the testbed has injected that channel over the link (INJ_SUN / INJ_GYRO /
    INJ_MAG with active = 1).

    Readings carry their sample time, so what the FSW sees depends on testbed time only, not on delivery order: a
    reading that arrives early (a fast-mode step past a drifting EM's cycle instant) is not used before its time,
    and one sampled at the cycle instant itself is not yet in the register (choice: the register holds the sample
    taken before the read; it also lets fast mode know that everything before t has arrived once any reading
    stamped t has, see node.py).
    """

    HISTORY = 32  # readings kept per channel: 0.3 s of the 100 Hz magnetometer

    def __init__(self, em: EMConfig):
        self.fitted = frozenset(em.fitted_faces)
        self._hw: dict[tuple[str, int], deque[tuple[float, float | np.ndarray]]] = {}
        self._inj_sun: dict[int, float] = {}
        self._inj_gyro: dict[int, float] = {}
        self._inj_mag: np.ndarray | None = None
        self.ignored_unfitted = 0  # readings of sensors the EM does not have (it cannot see them)
        self.newest_t = -math.inf  # sample time of the newest reading seen

    def hardware(self, kind: str, face: int, value: float | Iterable[float], t: float) -> None:
        """A reading sampled at testbed time ``t`` from the rig's sensor (or its simulation standing in for it)."""
        if kind != "mag" and face not in self.fitted:
            self.ignored_unfitted += 1
            return
        v = np.asarray(value, dtype=float) if kind == "mag" else float(value)  # type: ignore[arg-type]
        self._hw.setdefault((kind, face if kind != "mag" else -1), deque(maxlen=self.HISTORY)).append((t, v))
        self.newest_t = max(self.newest_t, t)

    def inject(self, kind: str, face: int, value: float | Iterable[float], active: bool) -> None:
        table = self._inj_sun if kind == "sun" else self._inj_gyro
        if kind == "mag":
            self._inj_mag = np.asarray(value, dtype=float) if active else None
        elif active:
            table[face] = float(value)  # type: ignore[arg-type]
        else:
            table.pop(face, None)

    def _at(self, kind: str, face: int, t: float) -> float | np.ndarray | None:
        for ts, v in reversed(self._hw.get((kind, face), ())):
            if ts < t - 1e-9:
                return v
        return None

    @property
    def injected_sun(self) -> frozenset[int]:
        return frozenset(self._inj_sun)

    def read(self, t: float = math.inf) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(sunsensor_raw[6] mV, gy_gyro_out[6] rad/s, B_magnetometer[3] T) sampled before testbed time ``t``; a
        channel with nothing behind it reads 0."""
        sun, gyro = np.zeros(N_FACES), np.zeros(N_FACES)
        for face in self.fitted:
            for kind, out in (("sun", sun), ("gyro", gyro)):
                v = self._at(kind, face, t)
                if v is not None:
                    out[face] = v
        for face, v in self._inj_sun.items():
            sun[face] = v
        for face, v in self._inj_gyro.items():
            gyro[face] = v
        mag = self._at("mag", -1, t) if self._inj_mag is None else self._inj_mag
        return sun, gyro, np.zeros(3) if mag is None else np.array(mag, dtype=float)


class EmComputer:
    """FSW state, command table, sensor latch and clock of one EM; ``cycle()`` is one tsat_gnc at its due time.

    ``flight`` is the flight code run each cycle: the Python port's ``tsat_gnc`` or a compiled one
    (``rig.em.flight_c.CFlight(param).tsat_gnc``); everything around it is the same."""

    def __init__(self, param: FswParam, em: EMConfig | None = None, commands: Iterable[GroundCommand] = (),
                 clock: EmClock = EmClock(), t_boot: float = 0.0, flight: FlightCode = tsat_gnc):
        self.param = param
        self.flight = flight
        self.clock = clock
        self.fsw = FswState.initial(param)
        self.table = CommandTable(list(commands))
        em = em or EMConfig()
        self.latch = SensorLatch(em)
        self.ppu_faults = FaultBook(np.random.default_rng(0))  # thruster faults only, which draw no noise
        self.ppu = ThrusterBank(em.thrusters, self.ppu_faults)
        self._ppu_t: float | None = None
        self._ppu_sample = self.ppu.ppu(t_boot)
        self.boot(t_boot)
        self.rejected: dict[str, int] = {}
        self._last_cmd_num = 0
        self._n_executed = 0

    def boot(self, t_testbed: float) -> None:
        """Start the FSW clock at testbed time ``t_testbed``: cycle k falls k periods later by the EM's clock."""
        self._boot_local = self.clock.local(t_testbed)
        self.cycle_fsw_time = 0.0

    def next_cycle_t(self) -> float:
        """Testbed time at which the EM's own clock reaches the next cycle."""
        return self.clock.testbed(self._boot_local + self.fsw.time_cntr * self.param.cyc_period)

    def cycle(self) -> list[GroundCommand]:
        """One tsat_gnc on the sensor registers as of this cycle's instant (``next_cycle_t()``)."""
        fsw = self.fsw
        fsw.sunsensor_raw, fsw.gy_gyro_out, fsw.B_magnetometer = self.latch.read(self.next_cycle_t())
        # Choice: an injected sun sensor is read even if the EM's own configuration zeroes that channel (5.1.3
        # zeroes sensors that are missing or see only ambient light; the testbed injects precisely to fill them).
        fsw.ss_channels = frozenset(self.param.ss_channels_used) | self.latch.injected_sun
        self.cycle_fsw_time = fsw.time  # tsat_gnc advances fsw.time at its end; telemetry stamps the cycle start
        self._advance_ppu(self.next_cycle_t())
        done = self.flight(fsw, self.param, self.table)
        self.ppu.command(self.thr_cmd[:len(self.ppu)])
        if done:
            self._n_executed += len(done)
            self._last_cmd_num = done[-1].num
        return done

    def _advance_ppu(self, t: float) -> None:
        """The PPU from the last cycle to `t` under the levels commanded then, and its feedback at `t`."""
        if self._ppu_t is not None and t > self._ppu_t:
            self.ppu.advance(self._ppu_t, t - self._ppu_t)
        self._ppu_t = t
        self._ppu_sample = self.ppu.ppu(t)

    def inject_fault(self, fault: Fault) -> None:
        """A fault on the EM's own thrusters (an arc, a weak one), in testbed time; ValueError if it cannot apply."""
        self.ppu_faults.add(fault)

    def clear_faults(self, target: str, t: float) -> None:
        self.ppu_faults.clear(target, t)

    @property
    def thr_cmd(self) -> list[float]:
        return [float(c) for c in self.fsw.thr_cmd]

    def handle(self, name: str, values: Mapping[str, float]) -> None:
        """Apply one record from the testbed: a ground command or a sensor injection. A record the FSW cannot use
        (unknown face, bad command) is counted in ``rejected`` and dropped, as the flight software would."""
        try:
            if name == "CMD_GROUND":
                cmd = GroundCommand(values["ground_cmd_time"], int(values["ground_cmd_num"]),
                                    int(values["ground_cmd_intarg"]),
                                    tuple(float(values[f"ground_cmd_dubarg{i}"]) for i in range(1, 5)), "link")
                self.table.add(check_command(cmd, self.param, "CMD_GROUND"))
            elif name in ("INJ_SUN", "INJ_GYRO"):
                face = int(values["face"])
                if not 0 <= face < N_FACES:
                    raise ValueError(f"face {face}")
                key = "sunsensor_raw" if name == "INJ_SUN" else "gy_gyro_out"
                self.latch.inject("sun" if name == "INJ_SUN" else "gyro", face, values[key], bool(values["active"]))
            elif name == "CMD_PPU":
                self.ppu.set_hv(bool(values["hv_on"]))
            elif name == "INJ_MAG":
                self.latch.inject("mag", -1, [values[f"B_magnetometer_{i}"] for i in range(3)], bool(values["active"]))
            else:
                raise ValueError("not a testbed record")
        except (KeyError, ValueError) as exc:
            key = f"{name}: {exc.__class__.__name__}"
            self.rejected[key] = self.rejected.get(key, 0) + 1

    def telemetry(self) -> list[tuple[str, dict[str, float]]]:
        """This cycle's telemetry records in the link dictionary's names (fsw_link/tsat.dbc)."""
        f = self.fsw
        thr = np.zeros(N_THR_TLM)
        thr[:len(f.thr_cmd)] = f.thr_cmd[:N_THR_TLM]

        def arr(prefix: str, a: Iterable[float]) -> dict[str, float]:
            return {f"{prefix}_{i}": float(v) for i, v in enumerate(a)}

        return [
            ("TLM_STATUS", {"fsw_time": self.cycle_fsw_time, "time_cntr": float((f.time_cntr - 1) % 65536),
                            "mode": float(f.control_enabled), "use_attitude_kf": float(f.use_attitude_kf),
                            "gnd_cmd_executed": float(self._n_executed % 65536),
                            "last_gnd_cmd_num": float(self._last_cmd_num),
                            "fault": float(FAULT_THRUST_ALLOC if f.thr_fault else 0)}),
            ("TLM_SENSORS", {**arr("sunsensor_raw", f.sunsensor_raw), **arr("gy_gyro_out", f.gy_gyro_out),
                             **arr("B_magnetometer", f.B_magnetometer)}),
            ("TLM_MEASUREMENT", {**arr("sunvec_meas", f.sunvec_meas), **arr("att_quat_meas", f.att_quat_meas),
                                 **arr("body_rates_meas", f.body_rates_meas),
                                 "valid_sunvec_meas": float(f.valid_sunvec_meas)}),
            ("TLM_ESTIMATE", {**arr("att_quat", f.att_quat), **arr("body_rates", f.body_rates),
                              "Q_kf_trace": float(np.trace(f.Q_kf))}),
            ("TLM_GUIDANCE", {**arr("att_quat_cmd", f.att_quat_cmd), **arr("body_rates_cmd", f.body_rates_cmd)}),
            ("TLM_CONTROL", {**arr("torque_cmd", f.torque_cmd), **arr("thr_cmd", thr)}),
            ("TLM_PPU", self._ppu_record()),
        ]

    def _ppu_record(self) -> dict[str, float]:
        """TLM_PPU: the PPU's feedback at this cycle's instant, its unused channels at 0 V with the HV flag of all."""
        p, hv = self._ppu_sample, float(self.ppu.hv_on)
        out: dict[str, float] = {}
        for i in range(N_PPU_TLM):
            used = i < len(p.voltage_v)
            out[f"hv_enabled_{i}"] = hv
            out[f"polarity_{i}"] = float(p.polarity[i]) if used else 0.0
            out[f"ppu_voltage_{i}"] = p.voltage_v[i] if used else 0.0
            out[f"ppu_current_{i}"] = p.current_a[i] if used else 0.0
            out[f"thrust_est_{i}"] = p.thrust_est_n[i] if used else 0.0
        return out
