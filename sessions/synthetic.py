"""A synthetic session with known answers, written through the real SessionWriter: the analysis's test oracle and
the benchmark's one-hour session.

The body turns at `rate_deg_s` about SBF-Z (so the angle crosses +-180 deg and wraps); the EM's estimate is the
truth plus an attitude error that decays as `err0 * exp(-t / tau)` about Z, stamped on the EM's clock, which runs
`clock_offset_s` behind testbed time (the link's heartbeat reports that offset), and reaches the bus
`link_latency_s` late. The bus around it carries what a
real run does at full rate: truth at 100 Hz (simulated and routed), the magnetometer at 100 Hz, six sun sensors
and six gyros at 10 Hz, thruster and lamp state at 10 Hz, EM telemetry at 2 Hz, routing and heartbeats at 1 Hz.
"""

from __future__ import annotations

import math
from pathlib import Path

from bridge import messages as m
from bridge.attitude import quat_z
from sessions.writer import SessionWriter


def estimate_error_deg(t: float, err0: float, tau: float) -> float:
    """The attitude error the synthetic EM carries at testbed time `t`."""
    return err0 * math.exp(-t / tau)


def write_session(path: str | Path, duration_s: float, rate_deg_s: float = 10.0, err0_deg: float = 20.0,
                  tau_s: float = 30.0, clock_offset_s: float = 3.0, link_latency_s: float = 0.3,
                  report_offset: bool = True, rig: str = "rig1", procedure: str = "ad-rotating",
                  thrust: float = 0.25) -> dict[str, int]:
    """Write the session; returns the messages written per topic (as the recorder would report them).

    EM records arrive `link_latency_s` after their cycle; `report_offset` False leaves the link's clock estimate
    out of its heartbeat (an older link, or one that never saw a status record)."""
    w = SessionWriter(path, fsync=False)
    w.metadata("session", {"rig": rig, "synthetic": "true"})
    k = f"tsat/{rig}/"
    t0_ns = 1_700_000_000_000_000_000

    def put(key: str, msg: m.Msg) -> None:
        w.write(k + key, m.encode(msg), t0_ns + int(msg.t * 1e9))

    put("session/procedure", m.ProcedureStatus(t=0.0, procedure=procedure, step="start", state="running",
                                               params={"rate_deg_s": rate_deg_s}))
    n_steps = int(round(duration_s * 100))
    for i in range(n_steps + 1):
        t = i / 100.0
        angle = rate_deg_s * t
        truth = m.TruthAttitude(t=t, q=quat_z(math.radians(angle)), w=(0.0, 0.0, math.radians(rate_deg_s)),
                                angle_deg=angle, rate_deg_s=rate_deg_s)
        put("sim/truth/attitude", truth)
        put("truth/attitude", truth)
        mag = m.Magnetometer(t=t, b_tesla=(0.0, 0.0, 5e-5))
        put("sim/sensor/mag", mag)
        put("sensor/mag", mag)
        if i % 10 == 0:
            for face in range(6):
                for origin in ("sim/", ""):
                    put(f"{origin}sensor/sun/{face}", m.SunSensor(t=t, face=face, voltage_mv=20.0))
                    put(f"{origin}sensor/gyro/{face}", m.Gyro(t=t, face=face, rate_rad_s=0.17))
            put("actuator/thrusters", m.ThrusterState(t=t, commanded=[thrust, 0.0], actual=[thrust, 0.0],
                                                      torque=(0.0, 0.0, 2.5e-7)))
            put("lamp", m.Lamp(t=t, position_m=(-1.0, 0.0, 0.0), on=True, intensity=1.0, azimuth_deg=180.0))
        if i % 50 == 0:
            est = quat_z(math.radians(angle + estimate_error_deg(t, err0_deg, tau_s)))
            fsw_time, t = t - clock_offset_s, t + link_latency_s  # EM clock behind; the record arrives later
            put("em/telemetry/status", m.EmStatus(t=t, fsw_time=fsw_time, cycle=i // 50, mode=1, estimator=1,
                                                  flags=0))
            put("em/telemetry/sensors", m.EmSensors(t=t, fsw_time=fsw_time, ss_raw_mv=(0.0,) * 6,
                                                    gyro_raw_rad_s=(0.17,) * 6, sun_vec=(1.0, 0.0, 0.0),
                                                    sun_valid=(i // 50) % 4 == 0, mag_tesla=(0.0, 0.0, 5e-5)))
            put("em/telemetry/attitude", m.EmAttitude(t=t, fsw_time=fsw_time, q_meas=est, q_meas_valid=True,
                                                      q_est=est, w_est=truth.w, cov_trace=1e-3 * math.exp(-t / 60)))
            put("em/telemetry/control", m.EmControl(t=t, fsw_time=fsw_time, q_cmd=quat_z(math.radians(angle)), w_cmd=truth.w,
                                                    torque_cmd=(0.0, 0.0, 2.5e-7), thruster_cmd=[thrust, 0.0]))
            put("actuator/thrusters/cmd", m.ThrusterCommand(t=t, levels=[thrust, 0.0]))
            t -= link_latency_s
        if i % 100 == 0:
            for ch in ("truth", "mag", *(f"sun/{f}" for f in range(6)), *(f"gyro/{f}" for f in range(6))):
                put(f"routing/{ch}", m.SourceSelection(t=t, channel=ch, mode="sim", selected="sim"))
            for node in ("rig", "em", "vision", "route", "record", "session"):
                put(f"health/{node}", m.NodeHealth(t=t, node=node, pid=1, host="synthetic", uptime_s=t,
                                                   counters={"msgs_out": float(i)}))
            counters = {"link_clock_offset_s": clock_offset_s} if report_offset else {}
            put("health/link", m.NodeHealth(t=t, node="link", pid=1, host="synthetic", uptime_s=t, counters=counters))
    put("session/event", m.SessionEvent(t=duration_s, severity="info", node="session", kind="procedure_verdict",
                                        text="synthetic run done"))
    put("session/procedure", m.ProcedureStatus(t=duration_s, procedure=procedure, step="done", state="passed",
                                               verdict="pass", params={"rate_deg_s": rate_deg_s}))
    stats = w.close()
    return dict(stats.by_topic)
