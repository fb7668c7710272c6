"""Benchmark of the virtual EM's flight software (rig/em): time per control cycle of the full FSW (tsat_gnc, all
five tasks) and per UKF step, for the Python port (listing mode, the default) and the thesis listings compiled
from C (rig/em/c), against filterpy's UnscentedKalmanFilter on the same 7-state model, same run.

    .venv/bin/python bench/fsw.py [--cycles N]

Inputs are a static rig (face 3 on the lamp) with noisy sun sensors and gyros, so every cycle does a measurement
update. filterpy gets the same dynamics (rig.em.attitude_kf.propagate as fx, identity hx), Merwe points with the
same alpha/beta/k, Q, W and R; its state is renormalised after each step as gnc_attitude_kf does. The C is timed
bare (its state stays in the fswstate, only the sensor registers are written per call, through ctypes) and, for
the cycle, as the EM process runs it (rig.em.flight_c.CFlight.tsat_gnc: the Python FswState copied in and out).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

# Run as a script, bench/ is sys.path[0] and bench/rig.py would shadow the rig package: put the repo root there.
sys.path[0] = str(Path(__file__).resolve().parents[1])

import numpy as np  # noqa: E402
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter  # noqa: E402

from rig.em import CommandTable, FswState, gnc_attitude_kf, load_fswparam, propagate, quat_z, tsat_gnc  # noqa: E402
from rig.em.flight_c import CFlight  # noqa: E402
from rig.em.quat import angle_between  # noqa: E402


def inputs(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    sun = np.zeros((n, 6))
    sun[:, 3] = 42.0
    sun += 12.0 + rng.normal(0.0, 1.0, (n, 6))
    gyro = rng.normal(0.0, np.radians(0.14), (n, 6))
    return sun, gyro


def per_call_us(fn, n: int) -> float:
    t0 = time.perf_counter()
    for i in range(n):
        fn(i)
    return (time.perf_counter() - t0) / n * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=2000)
    n = ap.parse_args().cycles
    p = load_fswparam()
    sun, gyro = inputs(n)

    fsw, table = FswState.initial(p), CommandTable()

    def cycle(i: int) -> None:
        fsw.sunsensor_raw, fsw.gy_gyro_out = sun[i], gyro[i]
        tsat_gnc(fsw, p, table)

    t_cycle = per_call_us(cycle, n)
    cf = CFlight(p)
    c_fsw, c_table = FswState.initial(p), CommandTable()

    def c_cycle_em(i: int) -> None:
        c_fsw.sunsensor_raw, c_fsw.gy_gyro_out = sun[i], gyro[i]
        cf.tsat_gnc(c_fsw, p, c_table)

    t_c_cycle_em = per_call_us(c_cycle_em, n)
    cf.reset(p)
    cf.put_state(FswState.initial(p))

    def c_cycle(i: int) -> None:
        cf["sunsensor_raw"], cf["gy_gyro_out"] = sun[i], gyro[i]
        cf.call("tsat_gnc")

    t_c_cycle = per_call_us(c_cycle, n)

    q_meas = quat_z(0.0)
    rates = gyro[:, [3, 4, 2]] * np.array([-1.0, -1.0, 1.0])
    state = {"x": np.concatenate((p.att_quat0, p.body_rates0)), "Q": p.Q0_kf.copy()}

    def ours(i: int) -> None:
        r = gnc_attitude_kf(state["x"], state["Q"], q_meas, rates[i], np.zeros(3), p)
        state["x"], state["Q"] = r.x_hat, r.Q_kf

    def fx(x: np.ndarray, dt: float) -> np.ndarray:
        return propagate(x[:, None], dt, np.zeros(3), p)[:, 0]

    points = MerweScaledSigmaPoints(7, alpha=p.alpha_kf, beta=p.beta_kf, kappa=p.k_kf)
    ukf = UnscentedKalmanFilter(dim_x=7, dim_z=7, dt=p.cyc_period, hx=lambda x: x, fx=fx, points=points)
    ukf.x, ukf.P, ukf.Q, ukf.R = state["x"].copy(), p.Q0_kf.copy(), p.W_kf.copy(), p.R_kf.copy()

    def theirs(i: int) -> None:
        ukf.predict()
        ukf.update(np.concatenate((q_meas, rates[i])))
        ukf.x[:4] /= np.linalg.norm(ukf.x[:4])

    cf.reset(p)
    cf["att_quat"], cf["body_rates"], cf["Q_kf"] = p.att_quat0, p.body_rates0, p.Q0_kf
    cf["valid_sunvec_meas"], cf["att_quat_meas"], cf["M_tot"] = 1, q_meas, np.zeros(3)

    def c_ukf(i: int) -> None:
        cf["body_rates_meas"] = rates[i]
        cf.call("gnc_attitude_kf")

    t_ours = per_call_us(ours, n)
    t_c = per_call_us(c_ukf, n)
    t_theirs = per_call_us(theirs, n)
    d_att = np.degrees(angle_between(state["x"][:4], ukf.x[:4]))
    d_rate = np.degrees(np.abs(state["x"][4:] - ukf.x[4:]).max())
    dc_att = np.degrees(angle_between(state["x"][:4], cf["att_quat"]))
    dc_rate = np.degrees(np.abs(state["x"][4:] - cf["body_rates"]).max())

    def share(us: float) -> str:
        return f"= {us * 1e-6 / p.cyc_period:.3%} of the 2 Hz EM cycle, {us * 1e-5:.3%} of the 10 Hz design cycle"

    print(f"full FSW cycle, Python port (tsat_gnc):   {t_cycle:8.1f} us/cycle {share(t_cycle)}")
    print(f"full FSW cycle, C listings, bare:         {t_c_cycle:8.1f} us/cycle {share(t_c_cycle)}")
    print(f"full FSW cycle, C listings, in the EM:    {t_c_cycle_em:8.1f} us/cycle (FswState copied in and out)")
    print(f"UKF step, Python port gnc_attitude_kf:    {t_ours:8.1f} us/step")
    print(f"UKF step, C listing gnc_attitude_kf:      {t_c:8.1f} us/step")
    print(f"UKF step, filterpy UKF predict+update:    {t_theirs:8.1f} us/step")
    print(f"ratios: Python / C {t_ours / t_c:.2f}x, filterpy / Python {t_theirs / t_ours:.2f}x, "
          f"filterpy / C {t_theirs / t_c:.2f}x")
    print(f"estimates after {n} steps: Python vs filterpy {d_att:.2e} deg, {d_rate:.2e} deg/s; "
          f"Python vs C {dc_att:.2e} deg, {dc_rate:.2e} deg/s")


if __name__ == "__main__":
    main()
