"""The flight code in C behind the virtual EM: the compiled library (rig/em/cbuild.py) run on the EM's own state.

``CFlight`` holds one ``fswstate`` in memory laid out as the library's header says (it asks the library for each
field's offset and size, fswstate_layout.c), loads the fswparam values into it once, and per cycle copies the
Python ``FswState`` in, calls the C ``tsat_gnc`` and copies it back, so the EM process around it (sensor
registers, link, telemetry) is the same whichever flight code runs. The C has none of the port's departures: it
is the listing, or the lab's own code.
"""
from __future__ import annotations

import ctypes
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from .cbuild import LISTING_SRC, FswBuildError, build
from .fswparam import FswParam
from .guidance import CommandTable, GroundCommand
from .state import FswState

_D, _I = np.dtype(np.float64), np.dtype(np.intc)
MAX_GND_CMD, MAX_THR = 1000, 8
# (name, element type, shape) of every fswstate field the testbed touches (fswstate.h)
FIELDS: tuple[tuple[str, np.dtype, tuple[int, ...]], ...] = (
    ("eps", _D, ()), ("time_cntr", _I, ()), ("time", _D, ()), ("jd", _D, ()), ("jd0", _D, ()), ("PI", _D, ()),
    ("thr_cmd", _D, (MAX_THR,)), ("num_thr", _I, ()), ("cyc_period", _D, ()), ("max_gnd_cmd", _I, ()),
    ("ground_cmd_time", _D, (MAX_GND_CMD,)), ("ground_cmd_num", _I, (MAX_GND_CMD,)),
    ("ground_cmd_intarg", _I, (MAX_GND_CMD,)), ("ground_cmd_dubarg1", _D, (MAX_GND_CMD,)),
    ("ground_cmd_dubarg2", _D, (MAX_GND_CMD,)), ("ground_cmd_dubarg3", _D, (MAX_GND_CMD,)),
    ("ground_cmd_dubarg4", _D, (MAX_GND_CMD,)), ("ground_cmd_executed", _I, (MAX_GND_CMD,)),
    ("B_magnetometer", _D, (3,)), ("B_actual", _D, (3,)), ("sunsensor_raw", _D, (6,)), ("gy_gyro_out", _D, (6,)),
    ("body_rates", _D, (3,)), ("body_rates_cmd", _D, (3,)), ("att_quat", _D, (4,)), ("att_quat_cmd", _D, (4,)),
    ("num_panels", _I, ()), ("ss_thresh", _D, ()), ("sunvec_meas", _D, (3,)), ("sunvec_actual", _D, (3,)),
    ("valid_sunvec_meas", _I, ()), ("I", _D, (3, 3)), ("K_p", _D, ()), ("K_i", _D, ()), ("K_d", _D, ()),
    ("integ_term", _D, (3,)), ("torque_cmd", _D, (3,)), ("thr_alloc_tol", _D, ()), ("thr_alloc_maxiter", _I, ()),
    ("thr_torque_uvecs", _D, (MAX_THR, 3)), ("thr_torque_mag", _D, (MAX_THR,)), ("torque_thr", _D, (3,)),
    ("M_tot", _D, (3,)), ("Q_kf", _D, (7, 7)), ("W_kf", _D, (7, 7)), ("R_kf", _D, (7, 7)),
    ("body_rates_meas", _D, (3,)), ("att_quat_meas", _D, (4,)), ("use_attitude_kf", _I, ()), ("k_kf", _D, ()),
    ("alpha_kf", _D, ()), ("beta_kf", _D, ()), ("ss_full_scale", _D, ()), ("ss_min_vector_norm", _D, ()),
    ("integ_limit", _D, ()), ("ss_channel_used", _I, (6,)), ("gyro_axis_channel", _I, (3,)),
    ("gyro_axis_sign", _D, (3,)), ("control_enabled", _I, ()), ("thr_fault", _I, ()), ("n_thruster_99", _I, ()),
    ("n_alloc_fault", _I, ()),
)
FUNCTIONS = ("tsat_gnc", "gnc_sensor_processing", "gnc_process_ss", "gnc_process_gyro", "gnc_attitude_determination",
             "gnc_TRIAD", "gnc_attitude_kf", "gnc_guidance", "fsw_gnd_cmd", "gnc_attitude_cl", "gnc_torque_cmd",
             "gnc_cmd_prep", "gnc_thrust_alloc")
# FswState fields copied into the C state before a cycle and back after it (same names as fswstate)
_STATE_ARRAYS = ("sunsensor_raw", "gy_gyro_out", "B_magnetometer", "sunvec_meas", "body_rates_meas", "att_quat_meas",
                 "att_quat", "body_rates", "Q_kf", "att_quat_cmd", "body_rates_cmd", "integ_term", "torque_cmd",
                 "torque_thr", "M_tot")
_STATE_FLAGS = ("valid_sunvec_meas", "control_enabled", "use_attitude_kf", "thr_fault")


class _Field(ctypes.Structure):
    _fields_ = [("name", ctypes.c_char_p), ("offset", ctypes.c_size_t), ("size", ctypes.c_size_t)]


def _unsupported(param: FswParam) -> list[str]:
    """What the param asks of the flight code that only the Python port has."""
    out = sorted(param.fixes)
    if param.thr_deadband:
        out.append("thrusters.deadband")
    if param.num_thr > MAX_THR:
        out.append(f"more than {MAX_THR} thrusters")
    return out


_LIBS: dict[Path, ctypes.CDLL] = {}  # one dlopen per built library and process


def _load(src: Path) -> ctypes.CDLL:
    so = build(src)
    if so not in _LIBS:
        try:
            _LIBS[so] = ctypes.CDLL(str(so))
        except OSError as exc:
            raise FswBuildError(f"{src}: the compiled flight code does not load: {exc}") from None
    return _LIBS[so]


class CFlight:
    """One compiled flight code with its fswstate; ``tsat_gnc(fsw, param, table)`` is the port's call signature."""

    def __init__(self, param: FswParam, src: str | Path = LISTING_SRC):
        bad = _unsupported(param)
        if bad:
            raise FswBuildError(f"the C flight code is the listing; only --fsw python has {', '.join(bad)}")
        self.src = Path(src)
        self.lib = _load(self.src)
        self.lib.fswstate_size.restype = ctypes.c_size_t
        self.lib.fswstate_fields.restype = ctypes.POINTER(_Field)
        size = int(self.lib.fswstate_size())
        self._mem = np.zeros(size // 8 + 1, dtype=np.float64)  # 8-byte aligned backing store
        self.ptr = ctypes.c_void_p(self._mem.ctypes.data)
        layout = {}
        table = self.lib.fswstate_fields()
        i = 0
        while table[i].name is not None:
            layout[table[i].name.decode()] = (int(table[i].offset), int(table[i].size))
            i += 1
        self.v: dict[str, np.ndarray] = {}
        for name, dtype, shape in FIELDS:
            off, nbytes = layout[name]
            if nbytes != dtype.itemsize * int(np.prod(shape, dtype=int)):
                raise FswBuildError(f"{self.src}/fswstate.h: {name} is {nbytes} bytes, the testbed expects "
                                    f"{dtype.name}{list(shape) or ''}")
            self.v[name] = np.ndarray(shape, dtype, buffer=self._mem, offset=off)
        for fn in FUNCTIONS:
            getattr(self.lib, fn).argtypes = [ctypes.c_void_p]
        self.reset(param)

    def reset(self, param: FswParam) -> None:
        """A fresh fswstate loaded with ``param`` (as at boot): nothing left of earlier cycles or commands."""
        bad = _unsupported(param)
        if bad:
            raise FswBuildError(f"the C flight code is the listing; only --fsw python has {', '.join(bad)}")
        self._mem[:] = 0.0
        self.param = param
        self._n_cmds = 0
        self._load_param(param)

    def __setitem__(self, name: str, value) -> None:
        self.v[name][...] = value

    def __getitem__(self, name: str) -> np.ndarray:
        return self.v[name]

    def call(self, fn: str) -> None:
        """Run one flight-code function on the state (FUNCTIONS)."""
        getattr(self.lib, fn)(self.ptr)

    def _load_param(self, p: FswParam) -> None:
        """What initialize_fsw reads from fswparam (A.7), into the struct."""
        n = p.num_thr
        for name, value in (("eps", p.eps), ("PI", 3.14159265359), ("num_thr", n), ("cyc_period", p.cyc_period),
                            ("num_panels", 6), ("ss_thresh", p.ss_thresh), ("B_actual", p.B_actual),
                            ("sunvec_actual", p.sunvec_actual), ("I", p.inertia), ("K_p", p.K_p), ("K_i", p.K_i),
                            ("K_d", p.K_d), ("thr_alloc_tol", p.thr_alloc_tol),
                            ("thr_alloc_maxiter", p.thr_alloc_maxiter), ("W_kf", p.W_kf), ("R_kf", p.R_kf),
                            ("k_kf", p.k_kf), ("alpha_kf", p.alpha_kf), ("beta_kf", p.beta_kf),
                            ("ss_full_scale", p.ss_full_scale_mV), ("ss_min_vector_norm", p.ss_min_vector_norm),
                            ("integ_limit", p.integ_limit), ("gyro_axis_channel", p.gyro_axis_channel),
                            ("gyro_axis_sign", p.gyro_axis_sign)):
            self[name] = value
        self["thr_torque_uvecs"][:n] = p.thr_torque_uvecs
        self["thr_torque_mag"][:n] = p.thr_torque_mag

    def _load_commands(self, commands: Iterable[GroundCommand], executed: list[bool]) -> None:
        """Append the table's new rows to the ground_cmd arrays (the table only grows)."""
        cmds = list(commands)
        if len(cmds) > MAX_GND_CMD:
            raise FswBuildError(f"more than {MAX_GND_CMD} ground commands (fswstate's arrays)")
        for i in range(self._n_cmds, len(cmds)):
            c = cmds[i]
            self["ground_cmd_time"][i], self["ground_cmd_num"][i], self["ground_cmd_intarg"][i] = \
                c.time, c.num, c.intarg
            for k in range(4):
                self[f"ground_cmd_dubarg{k + 1}"][i] = c.dubargs[k]
        self._n_cmds = len(cmds)
        self["max_gnd_cmd"] = len(cmds)
        self["ground_cmd_executed"][:len(cmds)] = executed

    def put_state(self, fsw: FswState) -> None:
        n = self.param.num_thr
        for name in _STATE_ARRAYS:
            self[name] = getattr(fsw, name)
        for name in _STATE_FLAGS:
            self[name] = int(getattr(fsw, name))
        self["time_cntr"], self["time"] = fsw.time_cntr, fsw.time
        self["thr_cmd"][:n] = fsw.thr_cmd
        self["ss_channel_used"] = [int(ch in fsw.ss_channels) for ch in range(6)]

    def get_state(self, fsw: FswState) -> None:
        for name in _STATE_ARRAYS:
            setattr(fsw, name, self[name].copy())
        for name in _STATE_FLAGS:
            setattr(fsw, name, bool(self[name]))
        fsw.time_cntr, fsw.time = int(self["time_cntr"]), float(self["time"])
        fsw.thr_cmd = self["thr_cmd"][:self.param.num_thr].copy()

    def tsat_gnc(self, fsw: FswState, param: FswParam, table: CommandTable) -> list[GroundCommand]:
        """One cycle of the C flight code on ``fsw``; returns the ground commands it executed (port's contract)."""
        assert param is self.param, "CFlight was loaded with another fswparam"
        self._load_commands(table.commands, table.executed)
        before = self["ground_cmd_executed"][:len(table)].copy()
        n99, nfault = int(self["n_thruster_99"]), int(self["n_alloc_fault"])
        self.put_state(fsw)
        self.call("tsat_gnc")
        self.get_state(fsw)
        d99, dfault = int(self["n_thruster_99"]) - n99, int(self["n_alloc_fault"]) - nfault
        for _ in range(d99):
            fsw.count("thrust_alloc_thruster_99")
        for _ in range(dfault - d99):
            fsw.count("thrust_alloc_allocation")
        after = self["ground_cmd_executed"][:len(table)]
        done = []
        for i in np.flatnonzero(after != before):
            table.executed[i] = True
            done.append(table.commands[i])
        return done
