"""The virtual EM flown on the rig's TruthSim in-process (no bus): the thesis's tests of 5.2 and 5.3.1.

Figures printed here are quoted in rig/em/README.md (run with -s to see them).
"""
import numpy as np
import pytest

from rig import RigConfig, TruthSim
from rig.em import load_fswparam, quat_z
from rig.em.computer import EmClock, EmComputer
from rig.em.sim_loop import fly



def rig(seed, **tables):
    return RigConfig.from_dict({"sim": {"seed": seed}, **tables})


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_static_attitude_determination_converges(seed):
    # 5.2.1: face 3 toward the lamp (rig angle 0, lamp at azimuth 180), field along +Z, 2 Hz, 5 min, darkroom
    # (air, no thrusters), arbitrary initial estimate: 120 deg and 0.5 deg/s off; EM clock 3 s off, 20 ppm fast
    cfg = rig(seed, disturbances={"vacuum": False})
    p = load_fswparam().with_(att_quat0=quat_z(np.radians(120.0)), body_rates0=[0.0, 0.0, np.radians(0.5)],
                              control_enabled=False)
    log = fly(TruthSim(cfg), EmComputer(p, cfg.em, clock=EmClock(3.0, 20e-6)), 300.0)
    t_conv = log.converged_after(att_deg=1.0, rate_deg_s=0.05)
    print(f"\nstatic AD seed {seed}: converged after {t_conv} s (thesis ~100 s); final errors "
          f"{log.att_err_deg[-1]:.3f} deg, {log.rate_err_deg_s[-1]:.4f} deg/s")
    assert len(log.t) == 600  # 2 Hz for 5 min
    assert t_conv is not None and t_conv < 200.0


def test_rate_nulling_with_the_listing_never_fires():
    """The finding the chamber would produce: the listing asks for x/y torque (x/y estimate noise), the two Z
    thrusters cannot give it, and every allocation faults with all thrusters at 0 (A.6.5). The spin stays."""
    cfg = rig(0, initial={"rate_deg_s": 2.0})
    em = EmComputer(load_fswparam(), cfg.em)
    log = fly(TruthSim(cfg), em, 60.0, inject_missing=True)
    faults = sum(em.fsw.events.values())
    print(f"\nrate nulling, listing: {faults} allocation faults in {len(log.t)} cycles, rate {log.rate_deg_s[-1]:.3f} "
          f"deg/s after 60 s, max thruster command {log.thr_cmd.max():.2f}")
    assert faults >= len(log.t) - 2 and log.thr_cmd.max() == 0.0 and abs(log.rate_deg_s[-1]) > 1.9


def test_c_and_python_brake_the_same_closed_loop():
    """The compiled listings and the port in listing mode flying the same rate nulling (2 deg/s, missing sensors
    injected; an allocation tolerance of 2e-7 N m, above the x/y torque, so that the listing brakes at full thrust):
    the same telemetry every cycle, to rounding, and the same truth."""
    from rig.em.flight_c import CFlight

    cfg = rig(0, initial={"rate_deg_s": 2.0})
    p = load_fswparam().with_(thr_alloc_tol=2e-7)
    runs = []
    for flight in (None, CFlight(p).tsat_gnc):
        em = EmComputer(p, cfg.em, **({"flight": flight} if flight else {}))
        tlm = []
        log = fly(TruthSim(cfg), em, 90.0, inject_missing=True, on_cycle=lambda: tlm.append(em.telemetry()))
        runs.append((log, tlm))
    (log_py, tlm_py), (log_c, tlm_c) = runs
    assert log_py.thr_cmd[:, 1].max() > 0.99 and abs(log_py.rate_deg_s[-1]) < 1.5  # it brakes
    assert np.array_equal(log_py.thr_cmd, log_c.thr_cmd) and np.allclose(log_py.angle_deg, log_c.angle_deg, atol=1e-9)
    for cyc_py, cyc_c in zip(tlm_py, tlm_c, strict=True):
        for (name, vals_py), (name_c, vals_c) in zip(cyc_py, cyc_c, strict=True):
            assert name == name_c and vals_py.keys() == vals_c.keys()
            assert np.allclose(list(vals_py.values()), list(vals_c.values()), rtol=1e-9, atol=1e-12,
                               equal_nan=True), name  # the listing's TRIAD is NaN at 180 deg (README)


@pytest.mark.parametrize("seed", [0, 1])
def test_rate_nulling_from_2_deg_s(seed):
    # 5.3.1 in the chamber: 2 deg/s about Z, command zero rate and the lamp-facing attitude; the testbed injects
    # the sensors the EM lacks and the FSW reads them too; thrusters are the rig's (1e-6 N m, 0.15 s rise).
    # The listing plus the port's fixes (the x/y torque mask is the one that matters here).
    cfg = rig(seed, initial={"rate_deg_s": 2.0})
    p = load_fswparam().with_fixes()
    log = fly(TruthSim(cfg), EmComputer(p, cfg.em), 600.0, inject_missing=True)
    last = log.t > log.t[-1] - 120.0
    held = log.settled_after((np.abs(log.rate_deg_s) < 0.05) & (np.abs(log.angle_deg - log.angle_deg[-1]) < 1.0))
    print(f"\nrate nulling seed {seed}: max swing {log.angle_deg.max():.1f} deg, rate < 0.05 deg/s and attitude "
          f"held within 1 deg from {held} s; last 2 min |rate| <= {np.abs(log.rate_deg_s[last]).max():.4f} deg/s, "
          f"angle {log.angle_deg[last].min():.2f}..{log.angle_deg[last].max():.2f} deg")
    assert abs(log.rate_deg_s[0]) > 1.9
    assert np.all(np.abs(log.rate_deg_s[last]) < 0.05)
    assert np.ptp(log.angle_deg[last]) < 2.0
    assert np.any(log.thr_cmd[:, 1] > 0.99)  # it really braked at full thrust


@pytest.mark.parametrize("rate_deg_s", [2.0, 5.0, 10.0])
def test_constant_rotation_with_em_sensors_does_not_converge(rate_deg_s):
    # 5.2.3 / 6.1.4, the thesis's known weakness, kept as the baseline a better filter will be measured against:
    # only sun sensors 3 and 4, the UKF updates only on a full quaternion and TRIAD snaps to a face normal when a
    # single sensor sees the lamp, so the estimate never settles.
    cfg = rig(0, initial={"rate_deg_s": rate_deg_s}, disturbances={"vacuum": False})
    p = load_fswparam().with_(control_enabled=False)
    log = fly(TruthSim(cfg), EmComputer(p, cfg.em), 300.0)
    late = log.t > 200.0
    print(f"\nconstant rotation {rate_deg_s} deg/s: valid sun {log.valid_sun.mean():.0%} of cycles, last 100 s "
          f"attitude error median {np.median(log.att_err_deg[late]):.1f} deg, rate error median "
          f"{np.median(log.rate_err_deg_s[late]):.3f} deg/s")
    assert log.converged_after() is None
    assert np.median(log.att_err_deg[late]) > 5.0


def test_angle_slew_with_a_time_tagged_command():
    # 5.3.2: at rest facing the lamp, a ground command at FSW time 10 s asks for +90 deg about Z (face 4 on the lamp)
    from rig.em import GroundCommand
    from rig.em.guidance import ATT_QUAT

    cfg = rig(0)
    p = load_fswparam().with_fixes()  # the listing never fires on the rig (test above)
    cmd = GroundCommand(10.0, ATT_QUAT, 0, tuple(quat_z(np.radians(90.0))))
    log = fly(TruthSim(cfg), EmComputer(p, cfg.em, [cmd]), 600.0, inject_missing=True)
    late = log.t > 480.0
    arrived = log.settled_after((np.abs(log.angle_deg - 90.0) < 5.0) & (np.abs(log.rate_deg_s) < 0.05))
    print(f"\nangle slew 0 -> 90 deg: within 5 deg and 0.05 deg/s from {arrived} s; last 2 min angle "
          f"{log.angle_deg[late].min():.2f}..{log.angle_deg[late].max():.2f} deg")
    # before the command it only holds (it brakes against the gyro bias it ignores, 6.1.2, so it creeps a little)
    assert np.all(np.abs(log.angle_deg[log.t < 10.0]) < 2.0)
    assert log.angle_deg.max() > 80.0 and arrived is not None and arrived < 540.0
