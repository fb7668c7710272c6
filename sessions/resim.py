"""`hil resim`: estimators re-run on the sensor stream a session recorded, judged against the truth and against
what the EM estimated live.

What the EM read each cycle is in its TLM_SENSORS record (the six sun-sensor and gyro registers, the field); which
filter it ran is in TLM_STATUS; the thruster torque its UKF propagated with follows from the previous cycle's
TLM_CONTROL. Each estimator is run on exactly those inputs through the FSW's own sensor processing and TRIAD:

* ``ukf``: the thesis filter, the EM's own code (rig/em), so the re-run reproduces the recorded estimate (to the
  link's telemetry resolution: what is compared is the re-run's estimate against the recorded one);
* ``dmr`` and ``mekf``: the gyro-driven filters of rig/em/estimators.py, as the attitude-determination task
  `hil em --estimator NAME` flies live (rig/em/estimator_task.py).

Every cycle with a sensor record is re-run, also after the EM's own estimate stopped (a NaN filter state is not
sent). Judged against the simulator's own truth when the session recorded it (`sim/truth/attitude`: the camera
is a sensor too, and its rate, a 0.2 s regression, is 0.02 deg/s RMS and up to 0.12 deg/s off on a 5 deg/s
spin, more than the 0.05 deg/s criterion), else against the session's truth as `hil analyze` is.

The FSW parameters are the session's: the set-up the embedded testbed wrote for its procedure, rebuilt from the
recording's procedure and parameters (sessions.embedded), or `--fswparam FILE`. A sun sensor the testbed injected
on a face the EM lacks is read as the EM read it (the FSW reads injected channels whatever `channels_used` says);
injections are known from the registers: a face the EM lacks reads zero unless injected.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from bridge import messages as m
from bridge.attitude import attitude_error, converged_s
from bridge.em_model import EMConfig
from rig.config import RigConfig
from rig.em import (ESTIMATORS, EstimatorTask, FswParam, FswState, gnc_attitude_determination,
                    gnc_sensor_processing, load_fswparam)
from sessions.analysis import ATT_CONVERGED_DEG, RATE_CONVERGED_DEG_S, load, truth_at
from sessions.session_file import SessionFile


class ResimError(ValueError):
    """A session that holds no EM sensor stream to re-run on; the message says what is missing."""


@dataclass
class Cycles:
    """One row per FSW cycle the session recorded (sensors and estimate both)."""

    t: np.ndarray            # testbed time of the cycle (the analysis's clock mapping)
    fsw_time: np.ndarray
    sun_raw: np.ndarray      # (n, 6) mV
    gyro_raw: np.ndarray     # (n, 6) rad/s
    mag: np.ndarray          # (n, 3) T
    use_kf: np.ndarray       # (n,) bool: the UKF was on (TLM_STATUS)
    thr_cmd: np.ndarray      # (n, k) the previous cycle's thruster commands (what M_tot was made of)
    live_q: np.ndarray       # (n, 4) the EM's estimate (NaN where it sent none: a NaN filter state)
    live_w: np.ndarray       # (n, 3)
    truth_q: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    truth_w: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    judged: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))   # the cycles of the procedure's run
    truth: str = "session"   # "simulation": the rig simulator's own state, recorded beside the routed truth


def load_cycles(sf: SessionFile) -> Cycles:
    k = sf.key
    sensors: dict[float, m.EmSensors] = {}
    attitude: dict[float, m.EmAttitude] = {}
    status: dict[float, m.EmStatus] = {}
    control: dict[float, m.EmControl] = {}
    att_order: list[float] = []              # the estimates' FSW times in file order, as analysis.load meets them
    for _topic, msg in sf.messages({k("em/telemetry/sensors"), k("em/telemetry/attitude"),
                                    k("em/telemetry/status"), k("em/telemetry/control")}):
        for kind, table in ((m.EmSensors, sensors), (m.EmAttitude, attitude), (m.EmStatus, status),
                            (m.EmControl, control)):
            if isinstance(msg, kind):
                table[round(msg.fsw_time, 6)] = msg
        if isinstance(msg, m.EmAttitude):
            att_order.append(round(msg.fsw_time, 6))
    times = sorted(sensors)                  # every cycle the EM read: its estimate stops if its filter goes NaN
    if len(times) < 2 or not attitude:
        raise ResimError(f"{sf.path}: {len(times)} FSW cycle(s) of sensor telemetry and {len(attitude)} estimate(s): "
                         f"a session with the EM (or the virtual EM) and its link is needed")
    series = load(sf, run_only=False)        # the analysis's mapping of FSW time onto testbed time, every cycle
    est_fsw = np.array(att_order)
    offset = series.est_t - est_fsw          # testbed minus FSW time at each estimate; between them, interpolated
    t = np.array(times) + np.interp(times, est_fsw, offset)
    width = max((len(c.thruster_cmd) for c in control.values()), default=0)
    prev, thr = np.zeros(width), []
    for x in times:                          # M_tot of a cycle comes from the cycle before it
        thr.append(prev)
        if x in control:
            c = control[x].thruster_cmd
            prev = np.array(list(c) + [0.0] * (width - len(c)))
    cyc = Cycles(t=np.asarray(t, float), fsw_time=np.array(times),
                 sun_raw=np.array([sensors[x].ss_raw_mv for x in times], float),
                 gyro_raw=np.array([sensors[x].gyro_raw_rad_s for x in times], float),
                 mag=np.array([sensors[x].mag_tesla for x in times], float),
                 use_kf=np.array([bool(status[x].estimator) if x in status else True for x in times]),
                 thr_cmd=np.array(thr, float).reshape(len(times), width),
                 live_q=np.array([attitude[x].q_est if x in attitude else [np.nan] * 4 for x in times], float),
                 live_w=np.array([attitude[x].w_est if x in attitude else [np.nan] * 3 for x in times], float))
    cyc.truth = "simulation" if sf.counts.get(k("sim/truth/attitude")) else "session"
    if cyc.truth == "simulation":            # the simulator's exact state, not the camera (a sensor of its own)
        rows = [(msg.t, *msg.q, msg.angle_deg, *msg.w) for _t, msg in sf.messages({k("sim/truth/attitude")})
                if isinstance(msg, m.TruthAttitude)]
        tr = np.array(sorted(rows), float).reshape(-1, 9)
        series = replace(series, truth_t=tr[:, 0], truth_q=tr[:, 1:5], truth_angle=tr[:, 5], truth_w=tr[:, 6:9])
    cyc.truth_q, _, cyc.truth_w = truth_at(series, cyc.t)
    run = series.statuses            # judged as `hil analyze` judges: over the procedure's run, if one ran
    cyc.judged = ((cyc.t >= run[0].t - 1e-9) & (cyc.t <= run[-1].t + 1e-9)) if len(run) > 1 else \
        np.ones(len(cyc.t), bool)
    return cyc


def session_fswparam(sf: SessionFile, override: str | Path | None) -> FswParam:
    """The FSW parameters the session ran with: `override`, else the embedded testbed's set-up for the recorded
    procedure and parameters, else the packaged defaults."""
    if override:
        return load_fswparam(override)
    name = sf.metadata.get("procedure", {}).get("name")
    if name:
        from sessions.embedded import write_setup
        from sessions.procedures import PROCEDURES

        if name in PROCEDURES:
            with tempfile.TemporaryDirectory() as tmp:
                # the seed drew the filter's initial estimate; the departures from the listing in force
                seed = int(sf.metadata.get("session", {}).get("seed", 1))
                fixes = sf.metadata.get("fsw", {}).get("departures", "")
                _rig, em_args = write_setup(PROCEDURES[name], sf.procedure_params(), Path(tmp), seed,
                                            fixes=[] if not fixes or fixes.startswith("none") else fixes.split(","))
                return load_fswparam(em_args[em_args.index("--fswparam") + 1])
    return load_fswparam()


def _channels(raw: np.ndarray, param: FswParam, em: EMConfig) -> frozenset[int]:
    injected = {f for f in em.missing_faces if raw[f] != 0.0}
    return frozenset(param.ss_channels_used) | injected


def run_estimator(name: str, cyc: Cycles, param: FswParam, rig: RigConfig, tick: Callable[[], None]
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The FSW's sensor processing and attitude-determination task on the recorded registers, cycle by cycle:
    the EM's own (TRIAD + UKF) for `ukf`, the task `hil em --estimator NAME` flies for the others."""
    determine = gnc_attitude_determination if name == "ukf" else \
        EstimatorTask(name, param, rig.em, rig.lamp.distance_m, 0.5 * rig.body.size_m)
    fsw = FswState.initial(param)
    qs, ws = [], []
    for i in range(len(cyc.t)):
        if name == "ukf" and i and cyc.fsw_time[i] - cyc.fsw_time[i - 1] > 1.5 * param.cyc_period:
            # A cycle whose registers were not recorded (the link loses TLM_SENSORS with a NaN TLM_MEASUREMENT):
            # the UKF steps one period per cycle and cannot be carried across it; no estimate from here on.
            qs.extend([[math.nan] * 4] * (len(cyc.t) - i))
            ws.extend([[math.nan] * 3] * (len(cyc.t) - i))
            for _ in range(len(cyc.t) - i):
                tick()
            break
        fsw.sunsensor_raw, fsw.gy_gyro_out, fsw.B_magnetometer = cyc.sun_raw[i], cyc.gyro_raw[i], cyc.mag[i]
        fsw.ss_channels = _channels(cyc.sun_raw[i], param, rig.em)
        fsw.use_attitude_kf = bool(cyc.use_kf[i])
        fsw.time = float(cyc.fsw_time[i])
        n = min(len(param.thr_torque_mag), cyc.thr_cmd.shape[1])
        fsw.M_tot = (cyc.thr_cmd[i, :n] * param.thr_torque_mag[:n]) @ param.thr_torque_uvecs[:n]
        gnc_sensor_processing(fsw, param)
        determine(fsw, param)
        qs.append(fsw.att_quat.copy())
        ws.append(fsw.body_rates.copy())
        tick()
    return np.array(qs), np.array(ws)


def figures(cyc: Cycles, q: np.ndarray, w: np.ndarray, p: dict[str, Any]) -> dict[str, Any]:
    """Errors against the truth over the procedure's run, and the ad procedures' verdict with the session's
    tolerances."""
    k = cyc.judged
    att = np.abs(np.degrees(attitude_error(q[k], cyc.truth_q[k])))
    rate = np.degrees(np.linalg.norm(w[k] - cyc.truth_w[k], axis=1))
    t = cyc.t[k]
    att_tol = float(p.get("att_tol_deg", ATT_CONVERGED_DEG))
    rate_tol = float(p.get("rate_tol_deg_s", RATE_CONVERGED_DEG_S))
    by = float(p.get("converge_by_s", math.inf))
    t0 = float(t[0])
    att_c, rate_c = converged_s(t, att < att_tol, t0), converged_s(t, rate < rate_tol, t0)
    ok = att_c is not None and rate_c is not None and att_c <= by and rate_c <= by
    has = np.isfinite(att) & np.isfinite(rate)      # a NaN filter state is no estimate (and never converged)
    rms = (lambda e: float(np.sqrt(np.mean(e[has] ** 2)))) if has.any() else (lambda e: math.nan)
    return {"estimates": int(has.sum()), "cycles": int(k.sum()),
            "attitude_error_deg_rms": rms(att), "attitude_error_deg_final": float(att[-1]),
            "rate_error_deg_s_rms": rms(rate), "rate_error_deg_s_final": float(rate[-1]),
            "attitude_converged_s": att_c, "rate_converged_s": rate_c,
            "verdict": "pass" if ok else "fail", "criteria": {"att_tol_deg": att_tol, "rate_tol_deg_s": rate_tol,
                                                              "converge_by_s": by},
            "series": {"t": t - t0, "att_err_deg": att, "rate_err_deg_s": rate}}


def resim(path: str | Path, estimators: list[str], fswparam: str | Path | None = None,
          rig_config: str | Path | None = None, progress: Callable[[], None] = lambda: None) -> dict[str, Any]:
    """Re-run `estimators` on the session at `path`; per estimator its figures, plus the live estimate's, and for
    the one the EM flew (the recording's fsw metadata; the thesis UKF before it named one) its largest departure
    from the recorded estimate."""
    unknown = [e for e in estimators if e not in ESTIMATORS]
    if unknown:
        raise ResimError(f"unknown estimator {unknown[0]!r}: expected {', '.join(ESTIMATORS)}")
    sf = SessionFile.open(path)
    cyc = load_cycles(sf)
    param = session_fswparam(sf, fswparam)
    rig = RigConfig.load(rig_config)
    p = sf.procedure_params()
    out: dict[str, Any] = {"session": str(path), "cycles": len(cyc.t), "truth": cyc.truth,
                           "live_estimator": sf.metadata.get("fsw", {}).get("estimator", "ukf"), "procedure":
                           sf.metadata.get("procedure", {}).get("name"), "live": figures(cyc, cyc.live_q,
                                                                                         cyc.live_w, p)}
    for name in estimators:
        q, w = run_estimator(name, cyc, param, rig, progress)
        res = figures(cyc, q, w, p)
        if name == out["live_estimator"]:              # the one the EM flew: the re-run must reproduce it
            live = np.isfinite(cyc.live_q).all(axis=1) & np.isfinite(q).all(axis=1)   # where both have one
            res["vs_live"] = {
                "attitude_deg_max": float(np.degrees(np.max(np.abs(attitude_error(q[live], cyc.live_q[live]))))),
                "rate_deg_s_max": float(np.degrees(np.max(np.linalg.norm(w[live] - cyc.live_w[live], axis=1))))}
        out[name] = res
    return out
