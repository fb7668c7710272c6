"""`hil analyze`: how good was the estimate against the truth, how well did control do, what did it cost in thrust.

Time base: the EM's estimates are placed on testbed time by the link's clock estimate (testbed time minus FSW time,
the `link_clock_offset_s` counter of the link node's heartbeat, latest value before each estimate, the first one
for estimates before it) applied to the FSW's own `fsw_time`; without it, the time the link published the record. Truth is interpolated to those times:
the quaternion by normalised linear interpolation on the same hemisphere (so q and -q never average to nothing),
the continuous multi-turn angle linearly, rates linearly. Angle differences are wrapped to +-180 deg. Convergence
and settling times count from the first estimate (AD) or from the control law's first closed-loop cycle (control).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bridge import messages as m
from bridge.attitude import attitude_error, converged_s, wrap, yaw
from sessions.metrics import rms
from sessions.session_file import SessionFile

ATT_CONVERGED_DEG = 1.0
RATE_CONVERGED_DEG_S = 0.05
SETTLED_DEG = 2.0


@dataclass
class Series:
    """The arrays one session's figures and plots are computed from."""

    truth_t: np.ndarray
    truth_q: np.ndarray
    truth_angle: np.ndarray
    truth_w: np.ndarray
    est_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    est_q: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    est_w: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    cov_trace: np.ndarray = field(default_factory=lambda: np.zeros(0))
    ctl_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    ctl_q: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    ctl_w: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    closed_loop_t: float | None = None
    sun_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    sun_valid: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    thr_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    thr_levels: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    events: list[dict[str, Any]] = field(default_factory=list)
    statuses: list[m.ProcedureStatus] = field(default_factory=list)
    t_first: float = math.nan
    t_last: float = math.nan


def load(sf: SessionFile) -> Series:
    """Decode only what the analysis needs (truth, EM telemetry, thruster commands, link health, events)."""
    k = sf.key
    truth_key = k("truth/attitude") if sf.counts.get(k("truth/attitude")) else k("sim/truth/attitude")
    topics = {truth_key, k("em/telemetry/attitude"), k("em/telemetry/control"), k("em/telemetry/sensors"),
              k("em/telemetry/status"), k("actuator/thrusters/cmd"), k("health/link"), k("session/event"),
              k("session/procedure")}
    truth: list[tuple] = []
    att, ctl, sens, thr = [], [], [], []
    offsets: list[tuple[float, float]] = []  # (testbed time, link clock offset)
    s_events: list[dict[str, Any]] = []
    statuses: list[m.ProcedureStatus] = []
    closed_loop_t = None
    t_first, t_last = math.inf, -math.inf
    fast = sf.metadata.get("session", {}).get("mode") == "fast"
    for topic, msg in sf.messages(topics):
        if not isinstance(msg, (m.NodeHealth, m.SessionEvent)):  # heartbeats and events come on wall-clock timers
            t_first, t_last = min(t_first, msg.t), max(t_last, msg.t)
        if isinstance(msg, m.TruthAttitude):
            if topic == truth_key:
                truth.append((msg.t, *msg.q, msg.angle_deg, *msg.w))
        elif isinstance(msg, m.EmAttitude):
            att.append(msg)
        elif isinstance(msg, m.EmControl):
            ctl.append(msg)
        elif isinstance(msg, m.EmSensors):
            sens.append((msg.t, msg.sun_valid))
        elif isinstance(msg, m.EmStatus):
            if msg.mode == 1 and closed_loop_t is None:
                closed_loop_t = msg.t
        elif isinstance(msg, m.ThrusterCommand):
            thr.append((msg.t, msg.levels))
        elif isinstance(msg, m.NodeHealth):
            if "link_clock_offset_s" in msg.counters:
                offsets.append((msg.t, msg.counters["link_clock_offset_s"]))
        elif isinstance(msg, m.SessionEvent):
            s_events.append({"t": msg.t, "severity": msg.severity, "node": msg.node, "kind": msg.kind,
                             "text": msg.text})
        elif isinstance(msg, m.ProcedureStatus):
            statuses.append(msg)
    tr = np.array(truth, float).reshape(-1, 9)
    order = np.argsort(tr[:, 0], kind="stable")
    tr = tr[order]
    s = Series(truth_t=tr[:, 0], truth_q=tr[:, 1:5], truth_angle=tr[:, 5], truth_w=tr[:, 6:9], events=s_events,
               statuses=statuses, closed_loop_t=closed_loop_t, t_first=t_first, t_last=t_last)
    if fast:  # the link stamps each record at the EM's own instant: exact, no clock estimate needed
        offsets = []
    if att:
        s.est_t = _on_testbed_time(att, offsets)
        s.est_q = np.array([a.q_est for a in att], float)
        s.est_w = np.array([a.w_est for a in att], float)
        s.cov_trace = np.array([a.cov_trace for a in att], float)
    if ctl:
        s.ctl_t = _on_testbed_time(ctl, offsets)
        s.ctl_q = np.array([c.q_cmd for c in ctl], float)
        s.ctl_w = np.array([c.w_cmd for c in ctl], float)
        if not thr:  # no thruster command stream recorded: the FSW's own report of what it commanded
            thr = [(t, c.thruster_cmd) for t, c in zip(s.ctl_t, ctl)]
    if sens:
        s.sun_t, s.sun_valid = np.array([x[0] for x in sens]), np.array([x[1] for x in sens], bool)
    if thr:
        width = max(len(levels) for _, levels in thr)
        s.thr_t = np.array([t for t, _ in thr])
        s.thr_levels = np.array([list(lv) + [0.0] * (width - len(lv)) for _, lv in thr], float)
    if len(statuses) > 1:  # a procedure ran: its figures are of its run, not of the start-up or the shutdown after
        _keep_run(s, statuses[0].t, statuses[-1].t)
    return s


def _keep_run(s: Series, t0: float, t1: float) -> None:
    """Only what falls between a procedure's first and final status (testbed time, estimates on the EM's clock)."""
    def inside(t: np.ndarray) -> np.ndarray:
        return (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
    k = inside(s.est_t)
    s.est_t, s.est_q, s.est_w, s.cov_trace = s.est_t[k], s.est_q[k], s.est_w[k], s.cov_trace[k]
    k = inside(s.ctl_t)
    s.ctl_t, s.ctl_q, s.ctl_w = s.ctl_t[k], s.ctl_q[k], s.ctl_w[k]
    k = inside(s.sun_t)
    s.sun_t, s.sun_valid = s.sun_t[k], s.sun_valid[k]
    k = inside(s.thr_t)
    s.thr_t, s.thr_levels = s.thr_t[k], s.thr_levels[k]
    s.t_first, s.t_last = max(s.t_first, t0), min(s.t_last, t1)


def _on_testbed_time(records: list, offsets: list[tuple[float, float]]) -> np.ndarray:
    """FSW time plus the link's clock offset last reported before each record (the first one reported, for
    records before it); the arrival time `t` when the link never reported one."""
    arrival = np.array([r.t for r in records], float)
    if not offsets:
        return arrival
    off_t = np.array([o[0] for o in offsets])
    off_v = np.array([o[1] for o in offsets])
    i = np.clip(np.searchsorted(off_t, arrival, side="right") - 1, 0, None)
    return np.array([r.fsw_time for r in records], float) + off_v[i]


def truth_at(s: Series, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Truth (quaternion, continuous angle deg, body rate rad/s) interpolated at times `t` (clamped at the ends)."""
    tt = s.truth_t
    if tt.size == 0 or t.size == 0:
        return np.zeros((t.size, 4)), np.full(t.size, np.nan), np.zeros((t.size, 3))
    i = np.clip(np.searchsorted(tt, t) - 1, 0, max(tt.size - 2, 0))
    j = np.minimum(i + 1, tt.size - 1)
    span = np.where(tt[j] > tt[i], tt[j] - tt[i], 1.0)
    a = np.clip((t - tt[i]) / span, 0.0, 1.0)[:, None]
    q0, q1 = s.truth_q[i], s.truth_q[j]
    q1 = np.where(np.sum(q0 * q1, axis=1, keepdims=True) < 0.0, -q1, q1)
    q = (1 - a) * q0 + a * q1
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    angle = (1 - a[:, 0]) * s.truth_angle[i] + a[:, 0] * s.truth_angle[j]
    w = (1 - a) * s.truth_w[i] + a * s.truth_w[j]
    return q, angle, w


def _finite(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def analyze(path: str | Path) -> tuple[Series, dict[str, Any]]:
    """The series of one session and its figures, as `hil analyze --json` prints them."""
    sf = SessionFile.open(path)
    s = load(sf)
    return s, summarize(sf, s, sf.integrity())


def errors(s: Series) -> dict[str, np.ndarray]:
    """Estimate-vs-truth and command-vs-truth error series (used by the figures and the plots alike)."""
    q_t, angle_t, w_t = truth_at(s, s.est_t)
    out = {"att_err_deg": np.abs(np.degrees(attitude_error(s.est_q, q_t))) if s.est_t.size else np.zeros(0),
           "rate_err_deg_s": np.degrees(np.linalg.norm(s.est_w - w_t, axis=1)) if s.est_t.size else np.zeros(0),
           "est_angle_deg": angle_t + wrap(np.degrees(yaw(s.est_q)) - angle_t, 360.0) if s.est_t.size
           else np.zeros(0)}
    cq, c_angle, cw = truth_at(s, s.ctl_t)
    out["ctl_err_deg"] = wrap(c_angle - np.degrees(yaw(s.ctl_q)), 360.0) if s.ctl_t.size else np.zeros(0)
    out["ctl_rate_err_deg_s"] = np.degrees(cw[:, 2] - s.ctl_w[:, 2]) if s.ctl_t.size else np.zeros(0)
    return out


def duration_s(s: Series) -> float:
    """Testbed seconds the session covers: the procedure's run (first to final status) if one ran, else the span
    of the recorded testbed messages (never a wall-clock figure: heartbeats and events do not count)."""
    if len(s.statuses) > 1:
        return float(s.statuses[-1].t - s.statuses[0].t)
    return _finite(s.t_last - s.t_first) if math.isfinite(s.t_first) else 0.0


def summarize(sf: SessionFile, s: Series, integrity: dict[str, Any]) -> dict[str, Any]:
    """The figures; a verdict over a damaged or incomplete session says so in `verdict_note` (the `integrity`
    object lists what is missing)."""
    e = errors(s)
    att, rate = e["att_err_deg"], e["rate_err_deg_s"]
    t0_est = float(s.est_t[0]) if s.est_t.size else 0.0
    final = s.statuses[-1] if s.statuses else None
    ctl_err = e["ctl_err_deg"]
    closed = s.closed_loop_t is not None and s.ctl_t.size > 0
    if closed:
        in_loop = s.ctl_t >= s.closed_loop_t
        settling = converged_s(s.ctl_t[in_loop], np.abs(ctl_err[in_loop]) < SETTLED_DEG, s.closed_loop_t)
    impulse = {}
    if s.thr_t.size:
        dt = np.diff(np.append(s.thr_t, s.t_last))  # each level held until the next command (zero-order hold)
        impulse = {str(i): float(np.sum(s.thr_levels[:, i] * np.clip(dt, 0.0, None)))
                   for i in range(s.thr_levels.shape[1])}
    proc_name = final.procedure if final else sf.metadata.get("procedure", {}).get("name") or None
    verdict = final.verdict if final else (sf.metadata.get("procedure", {}).get("verdict") or None)
    return {
        "file": str(sf.path),
        "procedure": proc_name,
        "verdict": verdict if verdict in ("pass", "fail", "aborted") else None,
        "verdict_note": None if integrity["status"] == "complete" else
        f"over {'an' if integrity['status'] == 'incomplete' else 'a'} {integrity['status']} session: "
        f"{'; '.join(integrity['problems'])}",
        "params": (final.params if final else sf.procedure_params()),
        "duration_s": duration_s(s),
        "attitude_determination": {
            "error_deg_rms": rms(att), "error_deg_final": _finite(att[-1]) if att.size else None,
            "error_deg_max": _finite(att.max()) if att.size else None,
            "converged_s": converged_s(s.est_t, att < ATT_CONVERGED_DEG, t0_est)},
        "rate_determination": {
            "error_deg_s_rms": rms(rate), "error_deg_s_final": _finite(rate[-1]) if rate.size else None,
            "converged_s": converged_s(s.est_t, rate < RATE_CONVERGED_DEG_S, t0_est)},
        "control": {
            "error_deg_final": _finite(ctl_err[-1]) if closed else None,
            "rate_deg_s_final": _finite(e["ctl_rate_err_deg_s"][-1]) if closed else None,
            "settling_s": settling if closed else None},
        "thrusters": {"impulse_fraction_s": impulse},
        "sun_vector": {"valid_fraction": float(s.sun_valid.mean()) if s.sun_valid.size else None},
        "messages": {"count": sf.message_count, "by_topic": dict(sorted(sf.counts.items()))},
        "events": s.events,
        "integrity": integrity,
    }
