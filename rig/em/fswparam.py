"""The FSW parameters (the thesis's fswparam file, A.8) as TOML, validated on load.

Every key is required in the file given (the packaged ``fswparam.toml`` documents each default); an override file
may carry only the keys it changes, merged over the defaults with ``load_fswparam(path, base=...)``.
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from bridge.tables import merge

DEFAULT_FSWPARAM = Path(__file__).with_name("fswparam.toml")


class FswConfigError(ValueError):
    """A FSW config (fswparam or fswcmd) file is malformed; the message names the file and the key."""


@dataclass(frozen=True)
class FswParam:
    cyc_period: float
    eps: float
    use_attitude_kf: bool
    control_enabled: bool
    ss_full_scale_mV: float
    ss_thresh: float
    ss_min_vector_norm: float
    ss_channels_used: tuple[int, ...]
    gyro_axis_channel: tuple[int, int, int]
    gyro_axis_sign: np.ndarray
    B_actual: np.ndarray
    sunvec_actual: np.ndarray
    inertia: np.ndarray
    K_p: float
    K_i: float
    K_d: float
    integ_limit: float
    alpha_kf: float
    beta_kf: float
    k_kf: float
    W_kf: np.ndarray
    R_kf: np.ndarray
    Q0_kf: np.ndarray
    att_quat0: np.ndarray
    body_rates0: np.ndarray
    att_quat_cmd0: np.ndarray
    body_rates_cmd0: np.ndarray
    thr_torque_uvecs: np.ndarray
    thr_torque_mag: np.ndarray
    thr_alloc_tol: float
    thr_alloc_maxiter: int
    thr_deadband: float
    fixes: frozenset[str] = frozenset()  # departures from the listing in force (DEPARTURES; none = the listing)

    @property
    def num_thr(self) -> int:
        return len(self.thr_torque_mag)

    def with_(self, **changes: Any) -> "FswParam":
        """A copy with some parameters changed (tests, Monte Carlo), arrays coerced like the loader does."""
        if "fixes" in changes:
            changes["fixes"] = _fixes(changes["fixes"], "with_(fixes=...)")
        return replace(self, **{k: _coerce_like(getattr(self, k), v) for k, v in changes.items()})

    def with_fixes(self, *names: str) -> "FswParam":
        """A copy with these departures from the listing in force besides the current ones (none given: all)."""
        return self.with_(fixes=self.fixes | set(names or DEPARTURES))

    def fix(self, name: str) -> bool:
        """Whether departure ``name`` (one of DEPARTURES) is in force; an unknown name is a programming error."""
        assert name in DEPARTURES, name
        return name in self.fixes


# The port's repairs of the Appendix A listing, the keys of fswparam.toml's [departures] (documented there and in
# rig/em/README.md). None in force = the listing.
DEPARTURES = ("integ_clamp_both_ways", "sigma_align_to_mean", "meas_align_to_estimate", "flip_cross_covariance",
              "symmetrise_covariance", "repair_covariance", "triad_shepperd", "triad_degenerate_no_meas",
              "testbed_mask_wdot", "testbed_mask_torque", "normalise_att_quat_cmd")


def _fixes(names: Any, where: str) -> frozenset[str]:
    out = frozenset(names)
    unknown = sorted(out - set(DEPARTURES))
    if unknown:
        raise FswConfigError(f"{where}: unknown departure {unknown[0]!r} (known: {', '.join(DEPARTURES)})")
    return out


# (field, section, key, kind, shape): kind is "float", "int", "bool", "ints" or "array"
_SCHEMA: tuple[tuple[str, str, str, str, tuple[int, ...] | None], ...] = (
    ("cyc_period", "cycle", "cyc_period", "float", None),
    ("eps", "cycle", "eps", "float", None),
    ("use_attitude_kf", "cycle", "use_attitude_kf", "bool", None),
    ("control_enabled", "cycle", "control_enabled", "bool", None),
    ("ss_full_scale_mV", "sun_sensors", "full_scale_mV", "float", None),
    ("ss_thresh", "sun_sensors", "ss_thresh", "float", None),
    ("ss_min_vector_norm", "sun_sensors", "min_vector_norm", "float", None),
    ("ss_channels_used", "sun_sensors", "channels_used", "ints", None),
    ("gyro_axis_channel", "gyros", "axis_channel", "ints", (3,)),
    ("gyro_axis_sign", "gyros", "axis_sign", "array", (3,)),
    ("B_actual", "triad", "B_actual", "array", (3,)),
    ("sunvec_actual", "triad", "sunvec_actual", "array", (3,)),
    ("inertia", "spacecraft", "inertia", "array", (3, 3)),
    ("K_p", "control", "K_p", "float", None),
    ("K_i", "control", "K_i", "float", None),
    ("K_d", "control", "K_d", "float", None),
    ("integ_limit", "control", "integ_limit", "float", None),
    ("alpha_kf", "ukf", "alpha", "float", None),
    ("beta_kf", "ukf", "beta", "float", None),
    ("k_kf", "ukf", "k", "float", None),
    ("W_kf", "ukf", "W_diag", "array", (7,)),
    ("R_kf", "ukf", "R_diag", "array", (7,)),
    ("Q0_kf", "ukf", "Q0_diag", "array", (7,)),
    ("att_quat0", "ukf", "att_quat0", "array", (4,)),
    ("body_rates0", "ukf", "body_rates0", "array", (3,)),
    ("att_quat_cmd0", "guidance", "att_quat_cmd", "array", (4,)),
    ("body_rates_cmd0", "guidance", "body_rates_cmd", "array", (3,)),
    ("thr_torque_uvecs", "thrusters", "torque_uvecs", "array", (-1, 3)),
    ("thr_torque_mag", "thrusters", "torque_mag", "array", (-1,)),
    ("thr_alloc_tol", "thrusters", "alloc_tol", "float", None),
    ("thr_alloc_maxiter", "thrusters", "alloc_maxiter", "int", None),
    ("thr_deadband", "thrusters", "deadband", "float", None),
)
_DIAGONAL = {"W_kf", "R_kf", "Q0_kf"}  # stored as full 7x7 matrices, as fsw->W_kf etc.


def _coerce_like(old: Any, new: Any) -> Any:
    if isinstance(old, np.ndarray):
        arr = np.asarray(new, dtype=float)
        return np.diag(arr) if old.ndim == 2 and arr.ndim == 1 and old.shape[0] == arr.shape[0] else arr
    return new


def _value(raw: Any, kind: str, shape: tuple[int, ...] | None, where: str) -> Any:
    if kind == "bool":
        if not isinstance(raw, bool):
            raise FswConfigError(f"{where}: expected true/false, got {raw!r}")
        return raw
    if kind == "int":
        if isinstance(raw, bool) or not isinstance(raw, int) or raw < 1:
            raise FswConfigError(f"{where}: expected a positive integer, got {raw!r}")
        return raw
    if kind == "float":
        if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not np.isfinite(raw):
            raise FswConfigError(f"{where}: expected a finite number, got {raw!r}")
        return float(raw)
    if kind == "ints":
        if not isinstance(raw, list) or not all(isinstance(x, int) and not isinstance(x, bool) and 0 <= x < 6
                                                for x in raw):
            raise FswConfigError(f"{where}: expected a list of channel numbers 0..5, got {raw!r}")
        if shape is not None and len(raw) != shape[0]:
            raise FswConfigError(f"{where}: expected {shape[0]} entries, got {len(raw)}")
        return tuple(raw)
    try:
        arr = np.asarray(raw, dtype=float)
    except (TypeError, ValueError):
        raise FswConfigError(f"{where}: expected an array of numbers, got {raw!r}") from None
    assert shape is not None
    if arr.ndim != len(shape) or any(want not in (-1, got) for want, got in zip(shape, arr.shape)):
        raise FswConfigError(f"{where}: expected shape {shape} (-1 = any), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise FswConfigError(f"{where}: non-finite entry in {raw!r}")
    return arr


def _check(p: FswParam, name: str) -> None:
    """Cross-field checks whose failure would otherwise surface as NaNs in flight."""
    def bad(key: str, why: str) -> FswConfigError:
        return FswConfigError(f"{name}: {key}: {why}")
    if p.cyc_period <= 0:
        raise bad("cycle.cyc_period", "must be > 0")
    if len(p.thr_torque_uvecs) != len(p.thr_torque_mag) or len(p.thr_torque_mag) == 0:
        raise bad("thrusters.torque_mag", "needs one magnitude per row of thrusters.torque_uvecs")
    if p.thr_alloc_tol <= 0:
        raise bad("thrusters.alloc_tol", "must be > 0")
    if np.any(p.thr_torque_mag <= 0):
        raise bad("thrusters.torque_mag", "magnitudes must be > 0")
    if not np.allclose(np.linalg.norm(p.thr_torque_uvecs, axis=1), 1.0, atol=1e-6):
        raise bad("thrusters.torque_uvecs", "rows must be unit vectors")
    for key in ("B_actual", "sunvec_actual"):
        if not np.isclose(np.linalg.norm(getattr(p, key)), 1.0, atol=1e-6):
            raise bad(f"triad.{key}", "must be a unit vector")
    if np.linalg.norm(np.cross(p.B_actual, p.sunvec_actual)) < 1e-3:
        raise bad("triad.sunvec_actual", "is parallel to triad.B_actual: TRIAD needs two distinct directions")
    for key in ("W_kf", "R_kf", "Q0_kf"):
        if np.any(np.diag(getattr(p, key)) <= 0):
            raise bad(f"ukf.{key}", "diagonal entries must be > 0")
    if np.any(np.linalg.eigvalsh(p.inertia) <= 0) or not np.allclose(p.inertia, p.inertia.T):
        raise bad("spacecraft.inertia", "must be symmetric positive definite")
    if p.alpha_kf <= 0 or p.alpha_kf ** 2 * (7 + p.k_kf) <= 0:
        raise bad("ukf.alpha", "need alpha > 0 and n + lambda = alpha^2 (n + k) > 0")


def load_fswparam(path: str | Path | None = None, base: str | Path | None = DEFAULT_FSWPARAM) -> FswParam:
    """Load fswparam TOML; ``path`` is merged over ``base`` (the packaged defaults unless ``base=None``)."""
    raw: dict[str, Any] = {}
    names = []
    for p in (base, path):
        if p is None:
            continue
        names.append(str(p))
        try:
            with open(p, "rb") as f:
                raw = merge(raw, tomllib.load(f))
        except OSError as exc:
            raise FswConfigError(f"{p}: cannot read: {exc.strerror}") from None
        except tomllib.TOMLDecodeError as exc:
            raise FswConfigError(f"{p}: not valid TOML: {exc}") from None
    name = " over ".join(reversed(names)) or "<no file>"
    known = {(s, k) for _, s, k, _, _ in _SCHEMA} | {("departures", k) for k in DEPARTURES}
    for section, table in raw.items():
        if not isinstance(table, dict):
            raise FswConfigError(f"{name}: {section}: expected a [table]")
        for key in table:
            if (section, key) not in known:
                raise FswConfigError(f"{name}: {section}.{key}: unknown key")
    values: dict[str, Any] = {}
    for field_name, section, key, kind, shape in _SCHEMA:
        where = f"{name}: {section}.{key}"
        if key not in raw.get(section, {}):
            raise FswConfigError(f"{where}: missing")
        v = _value(raw[section][key], kind, shape, where)
        values[field_name] = np.diag(v) if field_name in _DIAGONAL else v
    fixes = set()
    for key in DEPARTURES:
        where = f"{name}: departures.{key}"
        if key not in raw.get("departures", {}):
            raise FswConfigError(f"{where}: missing")
        if _value(raw["departures"][key], "bool", None, where):
            fixes.add(key)
    values["fixes"] = frozenset(fixes)
    assert {f.name for f in fields(FswParam)} == set(values)
    param = FswParam(**values)
    _check(param, name)
    return param
