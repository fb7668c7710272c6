"""Two implementations, one behaviour: the thesis listings compiled from C (rig/em/c, run by rig/em/flight_c.py)
against the Python port in listing mode (no departures), function by function and for the whole cycle, on random
and edge-case inputs (Hypothesis).

Agreement is to 1e-12 relative, measured against the magnitude of the terms a value is computed from (``scale``):
the two round differently where the port uses numpy's vectorised reductions (BLAS sums in another order, LAPACK's
Cholesky and inverse against the listing's loops and custom_math's Gauss-Jordan), which is a few ulps of the
largest term, and a result that cancels to near zero (a torque balancing two larger terms, a covariance entry)
carries those ulps as a large relative error of its own. NaN must match NaN: the listing's NaNs (parallel TRIAD
vectors, a non-positive-definite covariance) are behaviour too. Where the element-wise code is the same in both
(sensor processing, TRIAD, thrust allocation, ground commands) they agree to the last bit.
"""
import copy

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from rig.em import (CommandTable, FswState, GroundCommand, fsw_gnd_cmd, gnc_attitude_kf, gnc_process_gyro,
                    gnc_process_ss, gnc_thrust_alloc, gnc_torque_cmd, gnc_TRIAD, load_fswparam, tsat_gnc)
from rig.em.attitude_kf import modified_chol, propagate, sigma_points
from rig.em.cbuild import FswBuildError
from rig.em.flight_c import CFlight
from rig.em.quat import properize, quat_to_dcm

REL = 1e-12
P = load_fswparam()
# no example database: a test leaves no files behind (a failure prints its example to reproduce it)
# derandomize: the same examples every run, so a verdict never depends on the draw (a new edge case is found by
# raising max_examples or dropping derandomize by hand, then kept as an @example).
FAST = settings(max_examples=1500, deadline=None, database=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow])
SLOW = settings(max_examples=1000, deadline=None, database=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow])


@pytest.fixture(scope="module")
def cf() -> CFlight:
    try:
        return CFlight(P)
    except FswBuildError as exc:  # no compiler on this machine: .ci/setup installs gcc
        pytest.fail(str(exc))


def agree(c, py, scale: float = 0.0, rel: float = REL) -> None:
    c, py = np.asarray(c, float), np.asarray(py, float)
    assert c.shape == py.shape
    nan_c, nan_py = np.isnan(c), np.isnan(py)
    assert np.array_equal(nan_c, nan_py), f"NaN in C {c} vs Python {py}"
    ok = ~nan_c
    tol = rel * np.maximum(np.maximum(np.abs(c[ok]), np.abs(py[ok])), scale)
    err = np.abs(c[ok] - py[ok])
    assert np.all((err <= tol) | (c[ok] == py[ok])), f"C {c} vs Python {py}: worst {np.max(err - tol):.3g} over tol"


finite = st.floats(-1e3, 1e3, allow_nan=False)
unit3 = st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(lambda v: np.linalg.norm(v) > 1e-3).map(
    lambda v: np.array(v) / np.linalg.norm(v))


@st.composite
def quaternions(draw, near_180: bool | None = None) -> np.ndarray:
    """Unit quaternions, often within a hair of 180 deg (q4 ~ 0, either sign)."""
    axis = draw(unit3)
    if near_180 is None:
        near_180 = draw(st.booleans())
    if near_180:
        q4 = draw(st.sampled_from([0.0, 1e-12, -1e-12, 1e-9, -1e-6, 1e-4, 3e-3, -3e-3]))
    else:
        q4 = draw(st.floats(-1, 1))
    return np.array([*(np.sqrt(1 - q4 * q4) * axis), q4])


# --- sensor processing -----------------------------------------------------------------------------------------

@st.composite
def sun_voltages(draw) -> np.ndarray:
    kind = draw(st.sampled_from(["random", "single", "threshold", "dark"]))
    if kind == "random":
        return np.array(draw(st.lists(st.floats(0, 60), min_size=6, max_size=6)))
    raw = np.zeros(6)
    if kind == "single":  # one lit sensor: TRIAD snaps to its normal
        raw[draw(st.integers(0, 5))] = draw(st.floats(0, 60))
    elif kind == "threshold":  # on the ss_thresh and min-norm boundaries
        for i in draw(st.lists(st.integers(0, 5), min_size=1, max_size=3)):
            raw[i] = draw(st.sampled_from([P.ss_thresh * P.ss_full_scale_mV, 0.3 * P.ss_full_scale_mV,
                                           np.nextafter(P.ss_thresh * P.ss_full_scale_mV, 99), 42.0]))
    return raw


@FAST
@given(raw=sun_voltages(), used=st.lists(st.booleans(), min_size=6, max_size=6))
def test_process_ss(cf, raw, used):
    cf["sunsensor_raw"], cf["ss_channel_used"] = raw, used
    cf.call("gnc_process_ss")
    valid, sunvec = gnc_process_ss(raw, P, [i for i in range(6) if used[i]])
    assert bool(cf["valid_sunvec_meas"]) == valid
    assert np.array_equal(cf["sunvec_meas"], sunvec)  # the same element-wise operations: bit for bit


@FAST
@given(gyro=st.lists(finite, min_size=6, max_size=6), chan=st.lists(st.integers(0, 5), min_size=3, max_size=3),
       sign=st.lists(st.sampled_from([-1.0, 1.0]), min_size=3, max_size=3))
def test_process_gyro(cf, gyro, chan, sign):
    p = P.with_(gyro_axis_channel=tuple(chan), gyro_axis_sign=sign)
    cf["gy_gyro_out"], cf["gyro_axis_channel"], cf["gyro_axis_sign"] = gyro, chan, sign
    cf.call("gnc_process_gyro")
    assert np.array_equal(cf["body_rates_meas"], gnc_process_gyro(np.array(gyro), p))


# --- TRIAD -----------------------------------------------------------------------------------------------------

@st.composite
def triad_inputs(draw):
    b_act, s_act = draw(unit3), draw(unit3)
    kind = draw(st.sampled_from(["attitude", "parallel", "zero_field", "near_180", "reference_parallel"]))
    q = draw(quaternions(near_180=kind == "near_180"))
    a = quat_to_dcm(q)
    b, s = a @ b_act * draw(st.floats(0.1, 100)), a @ s_act
    if kind == "parallel":
        s = b / np.linalg.norm(b)
    elif kind == "zero_field":
        b = np.zeros(3)
    elif kind == "reference_parallel":
        s_act = b_act.copy()
    return b, s, b_act, s_act


@FAST
@given(triad_inputs())
def test_triad(cf, inputs):
    b, s, b_act, s_act = inputs
    cf["B_magnetometer"], cf["sunvec_meas"], cf["B_actual"], cf["sunvec_actual"] = b, s, b_act, s_act
    cf.call("gnc_TRIAD")
    agree(cf["att_quat_meas"], gnc_TRIAD(b, s, b_act, s_act), rel=0.0)  # bit for bit, NaN for NaN


# --- the UKF ---------------------------------------------------------------------------------------------------

@st.composite
def covariances(draw) -> np.ndarray:
    kind = draw(st.sampled_from(["Q0", "random", "small", "not_pd"]))
    if kind == "Q0":
        return P.Q0_kf.copy()
    a = np.array(draw(st.lists(st.floats(-1, 1), min_size=49, max_size=49))).reshape(7, 7)
    q = a @ a.T * draw(st.sampled_from([1e-2, 1e-4, 1e-7])) + np.diag([1e-6] * 4 + [1e-8] * 3)
    if kind == "small":
        q = np.diag(np.diag(q)) * 1e-3
    if kind == "not_pd":  # the listing takes sqrt of a negative pivot
        q[6, 6] = -abs(q[6, 6])
    return q


@SLOW
@given(q=quaternions(), w=st.lists(st.floats(-0.2, 0.2), min_size=3, max_size=3), Q=covariances(),
       valid=st.booleans(), q_meas=quaternions(), w_meas=st.lists(st.floats(-0.2, 0.2), min_size=3, max_size=3),
       m_tot=st.lists(st.floats(-2e-6, 2e-6), min_size=3, max_size=3))
def test_attitude_kf(cf, q, w, Q, valid, q_meas, w_meas, m_tot):
    q_meas = properize(q_meas)  # as TRIAD delivers it
    ambiguous = hemisphere_ambiguous(np.concatenate((q, w)), Q, np.array(m_tot))
    cf["att_quat"], cf["body_rates"], cf["Q_kf"], cf["valid_sunvec_meas"] = q, w, Q, valid
    cf["att_quat_meas"], cf["body_rates_meas"], cf["M_tot"] = q_meas, w_meas, m_tot
    cf.call("gnc_attitude_kf")
    res = gnc_attitude_kf(np.concatenate((q, w)), Q, q_meas if valid else None, np.array(w_meas), np.array(m_tot), P)
    if ambiguous:
        assert np.array_equal(np.isnan(cf["att_quat"]), np.isnan(res.x_hat[:4]))
        return
    agree(same_hemisphere(cf["att_quat"], res.x_hat[:4]), res.x_hat[:4], scale=1.0)
    agree(cf["body_rates"], res.x_hat[4:], scale=max(np.max(np.abs(w)), np.max(np.abs(w_meas)), 1e-3))
    agree(cf["Q_kf"], res.Q_kf, scale=np.max(np.abs(Q)) + 1.0)  # quaternion terms ~1 enter every entry


def hemisphere_ambiguous(x_hat: np.ndarray, Q: np.ndarray, m_tot: np.ndarray, tol: float = 1e-12) -> bool:
    """Whether a sigma point's q4 is a rounding residue, before or after propagation. The listing makes each
    point's q4 >= 0 on its own: exactly at 180 deg (q4 = 0 in exact arithmetic) the sign of the residue picks the
    point's hemisphere, and any last-bit difference upstream (LAPACK's Cholesky against the listing's loops, one
    compiler against another) moves the point to the other side and the mean with it. There the two agree only
    in kind (finite or NaN alike); everywhere else to 1e-12."""
    try:
        X = sigma_points(x_hat, modified_chol(Q, P.alpha_kf, P.k_kf))
    except np.linalg.LinAlgError:
        return False  # NaN in both, checked as such
    if np.min(np.abs(X[3]) / np.linalg.norm(X[:4], axis=0)) < tol:
        return True
    return bool(np.min(np.abs(propagate(X, P.cyc_period, m_tot, P)[3])) < tol)


def same_hemisphere(q_c: np.ndarray, q_py: np.ndarray) -> np.ndarray:
    """q_c, or -q_c when the output's q4 is itself a rounding residue (the listing properizes it: q = -q)."""
    return -q_c if abs(q_py[3]) < 1e-12 and q_c @ q_py < 0 else q_c


# --- control law and thrust allocation -------------------------------------------------------------------------

@FAST
@given(q=quaternions(), q_cmd=quaternions(), w=st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3),
       w_cmd=st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3),
       integ=st.lists(st.sampled_from([0.0, 99.9, 100.0, 150.0, -250.0, -100.0]) | st.floats(-300, 300),
                      min_size=3, max_size=3),
       k_i=st.sampled_from([0.0, 1e-9, 1e-7]))
@example(q=np.array([0, 0, 1.0, 0]), q_cmd=np.array([0, 0, 0, 1.0]), w=[0, 0, 0], w_cmd=[0, 0, 0],
         integ=[100.0, 100.0, 100.0], k_i=1e-7)  # 180 deg off, integral at the clamp
def test_torque_cmd(cf, q, q_cmd, w, w_cmd, integ, k_i):
    p = P.with_(K_i=k_i)
    cf["att_quat"], cf["att_quat_cmd"], cf["body_rates"], cf["body_rates_cmd"] = q, q_cmd, w, w_cmd
    cf["integ_term"], cf["K_i"] = integ, k_i
    cf.call("gnc_torque_cmd")
    out = gnc_torque_cmd(q, np.array(w), q_cmd, np.array(w_cmd), np.array(integ), p)
    agree(cf["integ_term"], out.integ_term, scale=1.0)
    terms = max(p.K_p * 2, p.K_d * np.max(np.abs(np.subtract(w, w_cmd))), k_i * np.max(np.abs(out.integ_term)),
                float(np.max(np.abs(np.cross(w, p.inertia @ np.array(w))))))
    agree(cf["torque_cmd"], out.torque_cmd, scale=terms)


SIX = [[1, 0, 0], [0, 1, 0], [0, 0, 1], [-1, 0, 0], [0, -1, 0], [0, 0, -1]]
SKEW = (np.array([[1, 1, 0], [1, -1, 0], [-1, 0, 1], [0, -1, -1]]) / np.sqrt(2)).tolist()


@FAST
@given(torque=st.lists(st.floats(-1e-5, 1e-5) | st.sampled_from([0.0, 1e-8, 1e-6, -1e-6, 5e-6]),
                       min_size=3, max_size=3),
       layout=st.sampled_from(["testbed", "six", "skew", "one_sided"]), tol=st.sampled_from([1e-8, 1e-10, 2e-7]),
       maxiter=st.sampled_from([1, 2, 20, 200]))
def test_thrust_alloc(cf, torque, layout, tol, maxiter):
    uvecs = {"testbed": P.thr_torque_uvecs.tolist(), "six": SIX, "skew": SKEW, "one_sided": [[0, 0, 1], [0, 1, 0]]}
    u = np.array(uvecs[layout], float)
    mags = np.full(len(u), 1e-6)
    p = P.with_(thr_torque_uvecs=u, thr_torque_mag=mags, thr_alloc_tol=tol, thr_alloc_maxiter=maxiter)
    cf["num_thr"], cf["thr_alloc_tol"], cf["thr_alloc_maxiter"], cf["torque_cmd"] = len(u), tol, maxiter, torque
    cf["thr_torque_uvecs"][:len(u)], cf["thr_torque_mag"][:len(u)], cf["thr_fault"] = u, mags, 0
    try:
        cf.call("gnc_thrust_alloc")
        out = gnc_thrust_alloc(np.array(torque), p)
        agree(cf["thr_cmd"][:len(u)], out.thr_cmd, scale=1.0)
        agree(cf["torque_thr"], out.torque_thr, scale=1e-6)
        assert bool(cf["thr_fault"]) == (out.fault is not None)
    finally:
        cf._load_param(P)


# --- ground commands and the whole cycle -----------------------------------------------------------------------

commands = st.builds(GroundCommand, time=st.sampled_from([0.0, 0.5, 1.0, 1.0 + 1e-10, 3.0]) | st.floats(0, 5),
                     num=st.integers(1, 5), intarg=st.integers(0, 1),
                     dubargs=st.tuples(*[st.floats(-1, 1)] * 4))


@FAST
@given(cmds=st.lists(commands, max_size=8), times=st.lists(st.floats(0, 6), min_size=1, max_size=4))
def test_ground_commands(cf, cmds, times):
    py, table = FswState.initial(P), CommandTable(cmds)
    cf._n_cmds = 0
    cf._load_commands(cmds, [False] * len(cmds))
    cf.put_state(py)
    for t in sorted(times):
        py.time = t
        cf["time"] = t
        fsw_gnd_cmd(py, table, P)
        cf.call("fsw_gnd_cmd")
        assert [bool(e) for e in cf["ground_cmd_executed"][:len(cmds)]] == table.executed
        assert np.array_equal(cf["thr_cmd"][:P.num_thr], py.thr_cmd)
        assert np.array_equal(cf["att_quat_cmd"], py.att_quat_cmd)  # raw, as the listing copies it
        assert np.array_equal(cf["body_rates_cmd"], py.body_rates_cmd)
        assert (bool(cf["control_enabled"]), bool(cf["use_attitude_kf"])) == (py.control_enabled, py.use_attitude_kf)


@st.composite
def fsw_states(draw) -> FswState:
    fsw = FswState.initial(P)
    fsw.time_cntr = draw(st.integers(0, 1000))
    fsw.time = fsw.time_cntr * P.cyc_period
    fsw.sunsensor_raw = draw(sun_voltages())
    fsw.gy_gyro_out = np.array(draw(st.lists(st.floats(-0.1, 0.1), min_size=6, max_size=6)))
    fsw.B_magnetometer = draw(st.sampled_from([np.array([0.0, 0.0, 1.0]), np.zeros(3)]) | unit3)
    fsw.att_quat, fsw.att_quat_cmd = draw(quaternions()), draw(quaternions())
    fsw.body_rates = np.array(draw(st.lists(st.floats(-0.2, 0.2), min_size=3, max_size=3)))
    fsw.body_rates_cmd = np.array(draw(st.lists(st.floats(-0.05, 0.05), min_size=3, max_size=3)))
    fsw.Q_kf = draw(covariances())
    fsw.integ_term = np.array(draw(st.lists(st.sampled_from([0.0, 100.0, -500.0]) | st.floats(-200, 200),
                                            min_size=3, max_size=3)))
    fsw.thr_cmd = np.array(draw(st.lists(st.floats(0, 1), min_size=2, max_size=2)))
    fsw.M_tot = np.array([0.0, 0.0, draw(st.floats(-1e-6, 1e-6))])
    fsw.control_enabled, fsw.use_attitude_kf = draw(st.booleans()), draw(st.booleans())
    fsw.ss_channels = frozenset(draw(st.sets(st.integers(0, 5))))
    return fsw


@SLOW
@given(fsw=fsw_states(), cmds=st.lists(commands.filter(lambda c: c.num != 1 or c.intarg < 2), max_size=4),
       k_i=st.sampled_from([0.0, 1e-7]))
def test_whole_cycle(cf, fsw, cmds, k_i):
    p = P.with_(K_i=k_i)
    cf.reset(p)  # a fresh flight computer: the cycle's ground-command arrays start empty
    c = cf
    py_fsw, c_fsw = copy.deepcopy(fsw), copy.deepcopy(fsw)
    py_table, c_table = CommandTable(cmds), CommandTable(cmds)
    done_py = tsat_gnc(py_fsw, p, py_table)
    done_c = c.tsat_gnc(c_fsw, p, c_table)
    assert [x.num for x in done_c] == [x.num for x in done_py] and c_table.executed == py_table.executed
    assert (c_fsw.time_cntr, c_fsw.time) == (py_fsw.time_cntr, py_fsw.time)
    assert (c_fsw.valid_sunvec_meas, c_fsw.thr_fault) == (py_fsw.valid_sunvec_meas, py_fsw.thr_fault)
    assert c_fsw.events == py_fsw.events
    agree(c_fsw.sunvec_meas, py_fsw.sunvec_meas, rel=0.0)
    agree(c_fsw.att_quat_meas, py_fsw.att_quat_meas, rel=0.0)
    if fsw.use_attitude_kf and hemisphere_ambiguous(np.concatenate((fsw.att_quat, fsw.body_rates)), fsw.Q_kf,
                                                    fsw.M_tot):
        assert np.array_equal(np.isnan(c_fsw.att_quat), np.isnan(py_fsw.att_quat))
        return
    agree(same_hemisphere(c_fsw.att_quat, py_fsw.att_quat), py_fsw.att_quat, scale=1.0)
    agree(c_fsw.body_rates, py_fsw.body_rates, scale=0.2)
    agree(c_fsw.Q_kf, py_fsw.Q_kf, scale=np.max(np.abs(fsw.Q_kf)) + 1.0)
    agree(c_fsw.integ_term, py_fsw.integ_term, scale=1.0)
    agree(c_fsw.torque_cmd, py_fsw.torque_cmd, scale=max(2 * p.K_p, p.K_d * 0.25, k_i * 500))
    agree(c_fsw.thr_cmd, py_fsw.thr_cmd, scale=1.0)
    agree(c_fsw.M_tot, py_fsw.M_tot, scale=1e-6)


# --- the lab's own flight code, the build ----------------------------------------------------------------------

def _lab_copy(tmp_path, monkeypatch):
    from rig.em.cbuild import LISTING_SRC

    monkeypatch.setenv("TSAT_FSW_CACHE", str(tmp_path / "cache"))
    src = tmp_path / "lab"
    src.mkdir()
    for f in list(LISTING_SRC.glob("*.c")) + list(LISTING_SRC.glob("*.h")):
        if f.name != "fswstate_layout.c":
            (src / f.name).write_text(f.read_text())
    return src


def test_lab_sources_run_behind_the_same_mechanism(tmp_path, monkeypatch):
    """`hil em --fsw-src DIR`: the lab's C with the same fswstate names, here the listing with the integral
    clamped both ways, behaves as the port with that departure."""
    src = _lab_copy(tmp_path, monkeypatch)
    cl = src / "gnc_attitude_cl.c"
    cl.write_text(cl.read_text().replace(
        "      fsw->integ_term[intind] = fsw->integ_limit;\n    }",
        "      fsw->integ_term[intind] = fsw->integ_limit;\n    }\n"
        "    if(fsw->integ_term[intind] < -fsw->integ_limit) fsw->integ_term[intind] = -fsw->integ_limit;"))
    lab = CFlight(P, src)
    q = np.array([0.0, 0.0, -0.5, np.sqrt(0.75)])
    for flight, param in ((lab, P.with_fixes("integ_clamp_both_ways")), (CFlight(P), P)):
        flight["att_quat"], flight["att_quat_cmd"], flight["integ_term"] = q, [0, 0, 0, 1.0], [0, 0, -99.9]
        flight.call("gnc_torque_cmd")
        out = gnc_torque_cmd(q, np.zeros(3), np.array([0, 0, 0, 1.0]), np.zeros(3), np.array([0, 0, -99.9]), param)
        assert np.array_equal(flight["integ_term"], out.integ_term)
    assert lab["integ_term"][2] == -P.integ_limit


def test_build_errors_name_the_cause(tmp_path, monkeypatch):
    src = _lab_copy(tmp_path, monkeypatch)
    h = src / "fswstate.h"
    h.write_text(h.read_text().replace("  int n_alloc_fault;", ""))
    with pytest.raises(FswBuildError, match="n_alloc_fault"):
        CFlight(P, src)
    monkeypatch.setenv("CC", "no-such-cc")
    with pytest.raises(FswBuildError, match="no C compiler"):
        CFlight(P, src)
    with pytest.raises(FswBuildError, match="only --fsw python has integ_clamp_both_ways"):
        CFlight(P.with_fixes("integ_clamp_both_ways"))


def test_hil_em_refuses_departures_with_the_c_flight_code(tmp_path, capsys):
    from bridge.cli import main

    f = tmp_path / "fix.toml"
    f.write_text("[departures]\ntestbed_mask_torque = true\n")
    assert main(["em", "--can", "virtual:refuse", "--fsw", "c", "--fswparam", str(f)]) == 2
    err = capsys.readouterr().err
    assert "hil em:" in err and "testbed_mask_torque" in err and "Traceback" not in err
