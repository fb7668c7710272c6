"""Rig benchmark: how fast the truth sim runs, against Basilisk propagating the same rigid body in the same run.

    .venv/bin/python bench/rig.py                 # fast mode 600 s + real-time 60 s at 100 Hz
    .venv/bin/python bench/rig.py --rt-duration 600

Fast mode: simulated seconds per wall second (real-time factor) of
  * TruthSim, testbed mode, every sensor (6 sun, 6 gyro, magnetometer), thrusters, disturbances, no camera;
  * TruthSim in free 3-DOF mode, the same;
  * the bare RK4 rigid body (rig.dynamics) under a constant torque;
  * Basilisk (PyPI ``bsk``): a Spacecraft hub with the same inertia and an ExtForceTorque, its RK4 at the same step.
Real time: the rig node's pacing loop at 100 Hz against the wall clock, fraction of steps that missed their
deadline (finished after the slot of the next step began), on the node's real message path (loopback Zenoh),
against the same pacing loop doing no work (what the machine itself misses).
"""
from __future__ import annotations

import argparse
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bridge.deployment import Deployment, free_loopback_port  # noqa: E402
from bridge.node import Node  # noqa: E402
from rig.config import RigConfig  # noqa: E402
from bridge.attitude import quat_z  # noqa: E402
from rig.dynamics import RigidBody  # noqa: E402
from rig.node import PaceStats, RigNode  # noqa: E402
from rig.truth import TruthSim  # noqa: E402

TORQUE_NM = 1.0e-6     # one thruster at full throttle
W0 = 0.01              # rad/s about Z


def truth_sim_rtf(mode: str, duration: float) -> tuple[float, int]:
    cfg = RigConfig.from_dict({"sim": {"mode": mode}, "disturbances": {"vacuum": False}})
    sim = TruthSim(cfg, seed=1)
    sim.command_thrusters([0.5, 0.2])
    n, readings = round(duration / sim.dt), 0
    t0 = time.perf_counter()
    for _ in range(n):
        readings += len(sim.step().readings)
    return duration / (time.perf_counter() - t0), readings


def rigid_body_rtf(duration: float, dt: float) -> tuple[float, float]:
    cfg = RigConfig()
    body = RigidBody(cfg.body.inertia(), testbed=False, q=quat_z(0.0), w=(0.0, 0.0, W0))
    torque = (0.0, 0.0, TORQUE_NM)
    t0 = time.perf_counter()
    for _ in range(round(duration / dt)):
        body.step(dt, lambda q, w: torque)
    return duration / (time.perf_counter() - t0), body.w[2]


def basilisk_rtf(duration: float, dt: float) -> tuple[float, float]:
    from Basilisk.simulation import extForceTorque, spacecraft
    from Basilisk.utilities import SimulationBaseClass, macros

    cfg = RigConfig()
    sim = SimulationBaseClass.SimBaseClass()
    sim.CreateNewProcess("rig").addTask(sim.CreateNewTask("dyn", macros.sec2nano(dt)))
    sc = spacecraft.Spacecraft()
    sc.hub.mHub = cfg.body.mass_kg
    sc.hub.IHubPntBc_B = [list(r) for r in cfg.body.inertia()]
    sc.hub.omega_BN_BInit = [[0.0], [0.0], [W0]]
    sim.AddModelToTask("dyn", sc)
    ext = extForceTorque.ExtForceTorque()
    ext.extTorquePntB_B = [[0.0], [0.0], [TORQUE_NM]]
    sc.addDynamicEffector(ext)
    sim.AddModelToTask("dyn", ext)
    sim.InitializeSimulation()
    sim.ConfigureStopTime(macros.sec2nano(duration))
    t0 = time.perf_counter()
    sim.ExecuteSimulation()
    return duration / (time.perf_counter() - t0), sc.scStateOutMsg.read().omega_BN_B[2]


def bare_pacing(duration: float, dt: float) -> tuple[int, int, float]:
    """The peer for the real-time figure: the same WallClock pacing doing no work at all, so what it misses is
    the platform's scheduling (on a shared VM, vCPU steal), not the rig's."""
    from bridge.clock import WallClock

    clock, missed, worst = WallClock(), 0, 0.0
    t0 = clock.now()
    n = round(duration / dt)
    for k in range(n):
        clock.wait_until(t0 + k * dt)
        late = time.time() - (t0 + (k + 1) * dt)
        if late > 0.0:
            missed, worst = missed + 1, max(worst, late)
    return n, missed, worst


def node_run(duration: float, step_s: float, fast: bool, priority: bool = False) -> tuple[PaceStats, float]:
    """The rig node on a private loopback bus, every message published; returns its stats and wall seconds."""
    cfg = RigConfig.from_dict({"sim": {"step_s": step_s, "truth_rate_hz": 1.0 / step_s,
                                       "realtime_priority": priority}})
    dep = Deployment(rendezvous=f"tcp/127.0.0.1:{free_loopback_port()}")
    with Node("rig", dep, rig="bench") as node:
        rig = RigNode(node, cfg, seed=1, fast=fast)
        t0 = time.perf_counter()
        stats = rig.run(duration, threading.Event())
        return stats, time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=600.0, help="fast-mode simulated seconds (600)")
    ap.add_argument("--rt-duration", type=float, default=60.0, help="real-time run seconds (60; 600 for the spec)")
    ap.add_argument("--rt-rate", type=float, default=100.0, help="real-time step rate, Hz (100)")
    ap.add_argument("--no-rt", action="store_true", help="skip the real-time run")
    ap.add_argument("--rt-priority", action="store_true", help="run the rig's stepping thread SCHED_FIFO")
    args = ap.parse_args(argv)
    dt = RigConfig().sim.step_s
    d = args.duration
    print(f"fast mode, {d:.0f} s simulated at {1 / dt:.0f} Hz, no camera")
    rtf_tb, n_tb = truth_sim_rtf("testbed", d)
    print(f"  TruthSim testbed, all sensors : {rtf_tb:8.0f}x real time ({n_tb} sensor readings)")
    rtf_free, _ = truth_sim_rtf("free", d)
    print(f"  TruthSim free 3-DOF, all sens.: {rtf_free:8.0f}x real time")
    rtf_rb, w_rb = rigid_body_rtf(d, dt)
    print(f"  rig.dynamics RK4 rigid body   : {rtf_rb:8.0f}x real time")
    try:
        rtf_bsk, w_bsk = basilisk_rtf(d, dt)
    except ImportError as e:
        print(f"  Basilisk not available ({e}); pip install bsk")
        return 1
    print(f"  Basilisk Spacecraft RK4       : {rtf_bsk:8.0f}x real time")
    w_exact = W0 + TORQUE_NM / RigConfig().body.inertia()[2][2] * d
    print(f"  final rate: ours {w_rb:.12f}, Basilisk {w_bsk:.12f}, analytic {w_exact:.12f} rad/s")
    print(f"  ratio TruthSim(testbed, all sensors) / Basilisk rigid body: {rtf_tb / rtf_bsk:.2f}")
    print(f"  ratio rig.dynamics / Basilisk, same propagation          : {rtf_rb / rtf_bsk:.2f}")
    print(f"  target >= 200x: {'met' if rtf_tb >= 200 else 'NOT met'}")
    _, wall = node_run(d, dt, fast=True)
    print(f"  rig node, fast mode, every message on loopback Zenoh: {d / wall:8.0f}x real time")
    if not args.no_rt:
        stats, _ = node_run(args.rt_duration, 1.0 / args.rt_rate, fast=False, priority=args.rt_priority)
        frac = stats.missed / max(1, stats.steps)
        prio = ", SCHED_FIFO" if args.rt_priority else ""
        print(f"real time, {args.rt_duration:.0f} s at {args.rt_rate:.0f} Hz through the rig node{prio}: "
              f"{stats.steps} steps, {stats.missed} missed deadlines ({100 * frac:.3f} %), "
              f"worst lateness {1e3 * stats.worst_late_s:.2f} ms")
        n, bare_missed, bare_worst = bare_pacing(args.rt_duration, 1.0 / args.rt_rate)
        print(f"  peer, the same pacing doing nothing: {bare_missed} of {n} missed ({100 * bare_missed / n:.3f} %), "
              f"worst lateness {1e3 * bare_worst:.2f} ms")
        print(f"  ratio missed, rig node / peer: {frac / (bare_missed / n):.2f}" if bare_missed else
              "  ratio missed, rig node / peer: the peer missed none")
        print(f"  target < 0.1 %: {'met' if frac < 1e-3 else 'NOT met'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
