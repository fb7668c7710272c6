"""`hil identify`: the torques on the levitated EM, measured from a session's camera truth and thrust commands.

The rig's model about SBF-Z (rig/dynamics.py, rig/disturbances.py, rig/thrusters.py) is

    I angle'' = sum_i b_i u_i(t) + c - k sin(angle - angle_eq) + d(t),     d' = white noise of intensity q^2

where u_i is thruster i's command through the PPU's first-order rise (tau_s of the rig config), b_i its torque at
full thrust, c a constant torque, k the balance's yaw stiffness and d a random-walk torque; the camera measures the
angle with white noise of variance r^2.

Method: maximum likelihood for this linear Gaussian state-space model. A Kalman filter on the state (angle, rate,
d/I) gives the exact likelihood by the prediction-error decomposition; the parameters that enter linearly (initial
angle and rate, c, every b_i, and k through the two terms k cos(angle_eq) sin(angle) and k sin(angle_eq) cos(angle),
evaluated on the measured angle) are carried as fixed effects of the diffuse augmented filter (de Jong 1991), so
they come out by generalised least squares with their covariance, and only the ratio q/r is searched (a 1-D bounded
search of the concentrated log-likelihood). Why not a plain least-squares fit of the angle: the random-walk torque
makes the residuals strongly correlated over minutes, and ordinary least squares would report intervals several
times too narrow; the state-space likelihood accounts for that correlation exactly. The interval of q is from the
profile likelihood. Measurements more than 5 sigma from their prediction are dropped (counted) and the fit redone.

Torques are identified as angular accelerations; the inertia I_zz of the rig config turns them into N m, so a wrong
inertia scales every torque alike (the efficiencies too). Misalignment and efficiency are one factor about Z.
The PPU's measured voltage and current are not used yet: the link dictionary has no PPU telemetry.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np
from scipy.linalg import cho_factor, cho_solve
from scipy.signal import lfilter

from bridge import messages as m
from rig.config import RigConfig
from rig.thrusters import ThrusterGeometry
from sessions.files import unused_path
from sessions.session_file import SessionFile

Z95 = 1.959963984540054
FINE_S = 0.01          # grid of the thrust and stiffness integrals: the truth simulator's step
OUTLIER_SIGMA = 5.0
THRUSTER_REL_TOL = 0.025   # a thruster is identified when its 95 % interval is within +-5 %
MIN_FIRING_S = 1.0         # full-thrust seconds below which a thruster counts as not excited
MIN_TURN_DEG = 30.0        # angle span below which stiffness and the constant torque are hard to tell apart
NO_TURN_DEG = 1.0          # below it the session holds nothing on stiffness: left out of the fit
LOG_LAMBDA_BOUNDS = (-36.0, 0.0)  # log10 of (q / I / r)^2, s^-3: from no random walk to one swamping the camera


class IdentifyError(ValueError):
    """A session that cannot be identified; the message says what is missing."""


@dataclass
class Inputs:
    """What the fit needs from a session: angle measurements and thrust commands on testbed time."""

    t: np.ndarray               # measurement times, s
    angle_rad: np.ndarray       # unwrapped angle about SBF-Z
    cmd_t: np.ndarray           # command times, s
    cmd: np.ndarray             # (commands, thrusters) fractions 0..1
    angle_source: str


@dataclass
class Estimate:
    """One identified quantity: value, standard error and 95 % interval, and whether the session pinned it."""

    value: float | None     # None: the session holds no information on it
    std: float | None
    low: float | None       # None: open-ended
    high: float | None
    unit: str
    identified: bool
    note: str = ""


@dataclass
class Identification:
    thrusters: list[dict[str, Any]]
    constant_torque: Estimate
    stiffness: Estimate
    equilibrium_deg: float | None
    random_walk: Estimate
    camera_noise_deg: float
    inertia_kgm2: float
    tau_s: list[float]
    measurements: int
    outliers: int
    duration_s: float
    angle_source: str
    angle_span_deg: float
    residuals_deg: np.ndarray = field(repr=False)
    t: np.ndarray = field(repr=False)
    disturbance_Nm: np.ndarray = field(repr=False)

    def summary(self) -> dict[str, Any]:
        """The JSON figures (no arrays)."""
        out = {k: v for k, v in asdict(self).items() if not isinstance(v, np.ndarray)}
        out["identified_all_thrusters"] = all(t["torque_Nm"]["identified"] for t in self.thrusters)
        return out


# --- reading a session ---------------------------------------------------------------------------------------------


def load_inputs(sf: SessionFile, angle_source: str = "auto") -> Inputs:
    """The angle (the camera's by default; `truth` the routed truth, `sim` the simulator's) and thrust commands."""
    k = sf.key
    keys = {"vision": k("vision/angle"), "truth": k("truth/attitude"), "sim": k("sim/truth/attitude")}
    if angle_source == "auto":
        angle_source = next((s for s in ("vision", "truth", "sim") if sf.counts.get(keys[s])), "vision")
    if angle_source not in keys:
        raise IdentifyError(f"angle source {angle_source!r}: expected auto, vision, truth or sim")
    akey, ckey, tkey = keys[angle_source], k("actuator/thrusters/cmd"), k("em/telemetry/control")
    cmd_key = ckey if sf.counts.get(ckey) else tkey
    t, a, ct, cmd = [], [], [], []
    for topic, msg in sf.messages({akey, cmd_key}):
        if topic == akey:
            if isinstance(msg, m.VisionAngle):
                if msg.lost or msg.angle_deg is None:
                    continue
                t.append(msg.t)
                a.append(msg.angle_deg)
            elif isinstance(msg, m.TruthAttitude):
                t.append(msg.t)
                a.append(msg.angle_deg)
        elif isinstance(msg, m.ThrusterCommand):
            ct.append(msg.t)
            cmd.append(list(msg.levels))
        elif isinstance(msg, m.EmControl):
            ct.append(msg.t)
            cmd.append(list(msg.thruster_cmd))
    if len(t) < 20:
        raise IdentifyError(f"{sf.path}: {len(t)} angle measurement(s) on {akey}: a session with the camera (or the "
                            f"truth, --angle-source truth) is needed")
    n = max((len(c) for c in cmd), default=0)
    cmds = np.array([c + [0.0] * (n - len(c)) for c in cmd], float).reshape(len(cmd), n)
    order = np.argsort(t, kind="stable")
    corder = np.argsort(ct, kind="stable")
    return Inputs(np.asarray(t, float)[order], np.unwrap(np.radians(np.asarray(a, float)[order])),
                  np.asarray(ct, float)[corder], np.clip(np.nan_to_num(cmds[corder]), 0.0, 1.0), angle_source)


# --- the model -----------------------------------------------------------------------------------------------------


def _interval_integrals(t: np.ndarray, s_mid: np.ndarray, rate: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each interval [t_j, t_j+1]: the integral of `rate` (an acceleration sampled at the fine-step midpoints
    `s_mid`, each FINE_S long) and its contribution to the angle at the interval's end, int (t_j+1 - s) rate ds."""
    c1 = np.concatenate([[0.0], np.cumsum(rate * FINE_S)])
    c2 = np.concatenate([[0.0], np.cumsum(rate * FINE_S * s_mid)])
    idx = np.searchsorted(s_mid, t)
    u1 = c1[idx[1:]] - c1[idx[:-1]]
    u2 = t[1:] * u1 - (c2[idx[1:]] - c2[idx[:-1]])
    return u1, u2


def lagged_levels(cmd_t: np.ndarray, cmd: np.ndarray, tau_s: list[float], s0: float, n: int) -> np.ndarray:
    """Each thruster's mean thrust fraction over the fine steps [s0 + k FINE_S, +FINE_S): the commands held
    (zero before the first) through the first-order PPU rise, as rig/thrusters.py integrates it."""
    starts = s0 + FINE_S * np.arange(n)
    held = np.zeros((n, cmd.shape[1]))
    if cmd.size:
        idx = np.searchsorted(cmd_t, starts, side="right") - 1
        ok = idx >= 0
        held[ok] = cmd[idx[ok]]
    out = np.empty_like(held)
    for i, tau in enumerate(tau_s):
        a = math.exp(-FINE_S / tau)
        level = lfilter([0.0, 1.0 - a], [1.0, -a], held[:, i])     # level at each fine step's start
        out[:, i] = held[:, i] + (level - held[:, i]) * tau / FINE_S * (1.0 - a)
    return out


def regressors(inp: Inputs, tau_s: list[float], thrusters: list[int], stiffness: bool
               ) -> tuple[list[str], np.ndarray]:
    """The fixed-effect columns W (intervals, 3, p) of the state transition, in acceleration units: the initial
    angle and rate, the constant torque, the `thrusters` that fired and, if asked, the stiffness as
    -k sin(x - d) = k cos(d) (-sin x) + k sin(d) (cos x - 1) + k sin(d), x the angle from the session's mean (the
    last term goes into the constant column, and is taken back out of it in `identify`)."""
    t = inp.t
    n_fine = int(math.ceil((t[-1] - t[0]) / FINE_S)) + 1
    s_mid = t[0] + FINE_S * (np.arange(n_fine) + 0.5)
    h = np.diff(t)
    cols: list[tuple[str, np.ndarray, np.ndarray]] = [("c", h, 0.5 * h * h)]
    levels = lagged_levels(inp.cmd_t, inp.cmd, tau_s, t[0], n_fine)
    for i in thrusters:
        cols.append((f"b{i}", *_interval_integrals(t, s_mid, levels[:, i])))
    if stiffness:   # about the session's mean angle, so neither term is the constant torque in disguise
        x = np.interp(s_mid, t, inp.angle_rad) - float(np.mean(inp.angle_rad))
        cols.append(("k_cos", *_interval_integrals(t, s_mid, -np.sin(x))))
        cols.append(("k_sin", *_interval_integrals(t, s_mid, np.cos(x) - 1.0)))
    names = ["angle0", "rate0"] + [c[0] for c in cols]
    w = np.zeros((len(h), 3, len(names)))
    for j, (_, u1, u2) in enumerate(cols):
        w[:, 0, 2 + j] = u2
        w[:, 1, 2 + j] = u1
    return names, w


@dataclass
class _Pass:
    """One filter pass for a given random-walk ratio: whitened innovations and the concentrated likelihood."""

    log_lambda: float
    loglik: float
    beta: np.ndarray
    cov_unit: np.ndarray
    sigma2: float
    z: np.ndarray                    # standardised innovations at the estimate
    alpha_d: np.ndarray | None       # filtered random-walk acceleration at each measurement (if kept)


def _filter(t: np.ndarray, y: np.ndarray, w: np.ndarray, log_lambdas: np.ndarray,
            keep_states: bool = False) -> list[_Pass]:
    """The diffuse augmented Kalman filter, run for several random-walk ratios at once (unit measurement variance,
    process noise lambda x the unit random walk): one pass costs about the same for one ratio or twenty."""
    n, p = len(t), w.shape[2]
    lam = 10.0 ** np.asarray(log_lambdas, float)
    nl = len(lam)
    a = np.zeros((nl, 3))
    big_a = np.zeros((nl, 3, p))
    big_a[:, 0, 0] = big_a[:, 1, 1] = 1.0        # the initial angle and rate are fixed effects
    cov = np.zeros((nl, 3, 3))
    rows = np.empty((nl, n, 1 + p))
    log_s = np.zeros(nl)
    states = np.empty((nl, n, 1 + p)) if keep_states else None
    f = np.eye(3)
    unit_q = np.empty((3, 3))
    for j in range(n):
        if j:
            h = t[j] - t[j - 1]
            f[0, 1] = f[1, 2] = h
            f[0, 2] = 0.5 * h * h
            a = a @ f.T
            big_a = f @ big_a + w[j - 1]
            h2, h3 = h * h, h * h * h
            unit_q[:] = ((h2 * h3 / 20.0, h2 * h2 / 8.0, h3 / 6.0), (h2 * h2 / 8.0, h3 / 3.0, h2 / 2.0),
                         (h3 / 6.0, h2 / 2.0, h))
            cov = f @ cov @ f.T + lam[:, None, None] * unit_q
        s = cov[:, 0, 0] + 1.0
        k = cov[:, :, 0] / s[:, None]
        root = np.sqrt(s)
        e = y[j] - a[:, 0]
        e_b = big_a[:, 0, :].copy()
        rows[:, j, 0] = e / root
        rows[:, j, 1:] = e_b / root[:, None]
        log_s += np.log(s)
        a = a + k * e[:, None]
        big_a = big_a - k[:, :, None] * e_b[:, None, :]
        cov = cov - k[:, :, None] * cov[:, None, 0, :]
        if states is not None:
            states[:, j, 0] = a[:, 2]
            states[:, j, 1:] = big_a[:, 2, :]
    return [_concentrate(float(x), rows[i], float(log_s[i]), None if states is None else states[i])
            for i, x in enumerate(np.asarray(log_lambdas, float))]


def _concentrate(log_lambda: float, rows: np.ndarray, log_s: float, states: np.ndarray | None) -> _Pass:
    """Generalised least squares for the fixed effects from the whitened innovations, and de Jong's diffuse
    log-likelihood concentrated over the measurement variance."""
    n, p = rows.shape[0], rows.shape[1] - 1
    e, x = rows[:, 0], rows[:, 1:]
    scale = np.linalg.norm(x, axis=0)
    scale[scale == 0.0] = 1.0
    xs = x / scale                      # equilibrated columns: the normal equations stay well conditioned
    gram = xs.T @ xs
    eig = np.linalg.eigvalsh(gram)
    if eig[0] < 1e-12 * eig[-1]:
        raise IdentifyError("the session does not separate the parameters (no excitation at all?)")
    chol = cho_factor(gram)
    beta_s = cho_solve(chol, xs.T @ e)
    dof = n - p
    sigma2 = float(e @ e - (xs.T @ e) @ beta_s) / dof
    resid = e - xs @ beta_s
    beta = beta_s / scale
    log_det = 2.0 * float(np.sum(np.log(np.diag(chol[0])))) + 2.0 * float(np.sum(np.log(scale)))
    loglik = -0.5 * (dof * math.log(sigma2) + log_s + log_det)
    alpha_d = None if states is None else states[:, 0] + states[:, 1:] @ beta
    cov_unit = cho_solve(chol, np.eye(p)) / np.outer(scale, scale)
    return _Pass(log_lambda, loglik, beta, cov_unit, sigma2,
                 resid / math.sqrt(sigma2), alpha_d)


def _search(t: np.ndarray, y: np.ndarray, w: np.ndarray, tick: Callable[[], None]
            ) -> tuple[_Pass, tuple[float | None, float | None]]:
    """Maximise the concentrated likelihood over log10(lambda) and bracket its 95 % profile-likelihood interval
    (chi-square 1 dof: a drop of 1.92) in two batched passes: a one-decade grid over the whole range, then a
    0.1-decade grid around the best and around each crossing. An end still inside at the search bound is open
    (None). Returns the best pass, with its filtered states, and the interval of log10(lambda)."""
    lo_b, hi_b = LOG_LAMBDA_BOUNDS
    passes: dict[float, _Pass] = {}

    def run(xs: np.ndarray) -> None:
        tick()
        xs = np.unique(np.clip(np.round(xs, 3), lo_b, hi_b))
        passes.update({ps.log_lambda: ps for ps in _filter(t, y, w, xs[~np.isin(xs, list(passes))], True)})

    def crossings(cut: float, best: float) -> list[tuple[float, float] | None]:
        """Per side, the pair of neighbouring grid points between which the likelihood falls below `cut`."""
        out: list[tuple[float, float] | None] = []
        for side in (-1, 1):
            xs = sorted((x for x in passes if (x - best) * side >= 0), key=lambda x: abs(x - best))
            out.append(next(((x0, x1) for x0, x1 in zip(xs, xs[1:])
                             if passes[x0].loglik >= cut > passes[x1].loglik), None))
        return out

    drop = 0.5 * 3.841458820694124
    run(np.arange(lo_b, hi_b + 1e-9, 1.0))
    best = max(passes.values(), key=lambda ps: ps.loglik)
    fine = [np.arange(best.log_lambda - 1.0, best.log_lambda + 1.0 + 1e-9, 0.1)]
    fine += [np.arange(min(c), max(c) + 1e-9, 0.1) for c in crossings(best.loglik - drop, best.log_lambda) if c]
    run(np.concatenate(fine))
    best = max(passes.values(), key=lambda ps: ps.loglik)
    cut = best.loglik - drop
    ends: list[float | None] = []
    for pair in crossings(cut, best.log_lambda):
        if pair is None:
            ends.append(None)
            continue
        (x0, x1), (l0, l1) = pair, (passes[pair[0]].loglik, passes[pair[1]].loglik)
        ends.append(x0 + (x1 - x0) * (l0 - cut) / (l0 - l1))
    return best, (ends[0], ends[1])


# --- the whole identification --------------------------------------------------------------------------------------


def nominal_torques(cfg: RigConfig) -> list[float]:
    """Each thruster's full-thrust torque about Z as designed: efficiency 1, no misalignment."""
    return [ThrusterGeometry.of(replace(u, efficiency=1.0, misalignment_deg=(0.0, 0.0, 0.0))).full_torque_Nm[2]
            for u in cfg.em.thrusters.units]


def _estimate(value: float, std: float, unit: str, identified: bool, note: str = "") -> Estimate:
    value, std = float(value), float(std)
    return Estimate(value, std, value - Z95 * std, value + Z95 * std, unit, bool(identified), note)


def _absent(unit: str, note: str) -> Estimate:
    """A quantity the session gives no information on: left out of the fit."""
    return Estimate(None, None, None, None, unit, False, note)


def identify(inp: Inputs, cfg: RigConfig, progress: Callable[[], None] = lambda: None) -> Identification:
    """Fit the model to `inp`; `cfg` gives the inertia, the PPU rise times and the thrusters' design torques.
    A thruster that never fired, and the stiffness when the EM hardly turned, are left out of the fit (and said
    so): the data hold nothing on them, and fitting them anyway would only blur the rest."""
    inertia = cfg.body.inertia()[2][2]
    units = cfg.em.thrusters.units
    n_thr = max(inp.cmd.shape[1], len(units))
    cmd = np.zeros((len(inp.cmd_t), n_thr))
    cmd[:, :inp.cmd.shape[1]] = inp.cmd
    tau = [units[i].tau_s if i < len(units) else units[-1].tau_s for i in range(n_thr)]
    firing = [_full_thrust_seconds(inp.cmd_t, cmd[:, i], float(inp.t[-1])) for i in range(n_thr)]
    fired = [i for i in range(n_thr) if firing[i] > 1e-6]
    span = float(np.degrees(inp.angle_rad.max() - inp.angle_rad.min()))
    stiff = span >= NO_TURN_DEG
    work = replace(inp, cmd=cmd)
    outliers = 0
    for attempt in range(3):                 # fit, drop > 5 sigma innovations, refit (at most twice)
        names, w = regressors(work, tau, fired, stiff)
        best, (lam_lo, lam_hi) = _search(work.t, work.angle_rad, w, progress)
        bad = np.abs(best.z) > OUTLIER_SIGMA
        bad[:2] = False                      # the first innovations carry the diffuse start
        if not bad.any() or attempt == 2:
            break
        outliers += int(bad.sum())
        keep = ~bad
        work = replace(work, t=work.t[keep], angle_rad=work.angle_rad[keep])
    cov = best.cov_unit * best.sigma2
    std = np.sqrt(np.diag(cov))
    ix = {n: i for i, n in enumerate(names)}
    r = math.sqrt(best.sigma2)

    def torque(name: str) -> tuple[float, float]:
        return float(best.beta[ix[name]] * inertia), float(std[ix[name]] * inertia)

    nominal = nominal_torques(cfg) + [math.nan] * (n_thr - len(units))
    thrusters = []
    for i in range(n_thr):
        if i not in fired:
            note = "not excited: 0.00 full-thrust seconds (never fired)"
            tq, eff = _absent("N m", note), _absent("", note)
        else:
            b, sb = torque(f"b{i}")
            if firing[i] < MIN_FIRING_S:
                ok, note = False, f"not excited: {firing[i]:.2f} full-thrust seconds (needs {MIN_FIRING_S:g})"
            elif sb > THRUSTER_REL_TOL * abs(b):
                ok, note = False, f"interval +-{100 * Z95 * sb / abs(b):.1f} % is wider than +-5 %: fire it longer"
            else:
                ok, note = True, ""
            tq = _estimate(b, sb, "N m", ok, note)
            eff = _estimate(b / nominal[i], abs(sb / nominal[i]), "", ok, note) if nominal[i] else _absent("", note)
        thrusters.append({"index": i, "torque_Nm": asdict(tq), "nominal_Nm": nominal[i], "efficiency": asdict(eff),
                          "full_thrust_seconds": firing[i]})
    equilibrium = None
    if not stiff:
        c, sc = torque("c")
        stiffness = _absent("N m/rad", f"angle span {span:.2f} deg: no information on stiffness")
    else:
        kc, ks = torque("k_cos")[0], torque("k_sin")[0]
        k = math.hypot(kc, ks)
        sel = [ix["k_cos"], ix["k_sin"], ix["c"]]
        sub = cov[np.ix_(sel, sel)] * inertia ** 2
        # Delta method: |(kc, ks)| has the gradient (kc, ks)/k; the constant torque is c' - ks.
        g = np.array([kc, ks, 0.0]) / k if k > 0 else np.array([1.0, 0.0, 0.0])
        sk = float(math.sqrt(max(g @ sub @ g, 0.0)))
        gc = np.array([0.0, -1.0, 1.0])
        c, sc = torque("c")[0] - ks, float(math.sqrt(max(gc @ sub @ gc, 0.0)))
        significant = k > 2.0 * sk
        if span < MIN_TURN_DEG and not significant:
            note = (f"angle span {span:.1f} deg: turn it {MIN_TURN_DEG:g} deg or more to tell stiffness from a "
                    f"constant torque (below {k + Z95 * sk:.3g} N m/rad at 95 %)")
        else:
            note = "" if significant else f"not significant: below {k + Z95 * sk:.3g} N m/rad at 95 %"
        stiffness = _estimate(k, sk, "N m/rad", significant, note)
        if significant:
            equilibrium = math.degrees(float(np.mean(inp.angle_rad)) + math.atan2(ks, kc))
    q = inertia * r * math.sqrt(10.0 ** best.log_lambda)
    q_lo = inertia * r * math.sqrt(10.0 ** lam_lo) if lam_lo is not None else 0.0
    q_hi = inertia * r * math.sqrt(10.0 ** lam_hi) if lam_hi is not None else None
    q_ok = lam_lo is not None and q_hi is not None
    q_note = "" if q_ok else (f"not identified: at most {q_hi:.3g} N m/sqrt(s) at 95 %" if q_hi is not None
                              else "not identified")
    rw = Estimate(q, None, q_lo, q_hi, "N m/sqrt(s)", q_ok, q_note)
    return Identification(
        thrusters=thrusters, constant_torque=_estimate(c, sc, "N m", abs(c) > 2.0 * sc,
                                                       "" if abs(c) > 2.0 * sc else "not significant (interval "
                                                                                    "contains 0)"),
        stiffness=stiffness, equilibrium_deg=equilibrium, random_walk=rw,
        camera_noise_deg=math.degrees(r), inertia_kgm2=inertia, tau_s=tau, measurements=len(work.t),
        outliers=outliers, duration_s=float(work.t[-1] - work.t[0]), angle_source=inp.angle_source,
        angle_span_deg=span, residuals_deg=np.degrees(best.z * r), t=work.t, disturbance_Nm=best.alpha_d * inertia)


def _full_thrust_seconds(cmd_t: np.ndarray, levels: np.ndarray, t_end: float) -> float:
    """The integral of the held command up to `t_end` (seconds at full thrust)."""
    if cmd_t.size == 0:
        return 0.0
    ends = np.append(cmd_t[1:], max(t_end, cmd_t[-1]))
    return float(np.sum(levels * np.clip(ends - cmd_t, 0.0, None)))


# --- what the operator takes away ----------------------------------------------------------------------------------


def _fmt(e: dict[str, Any] | Estimate) -> str:
    d = asdict(e) if isinstance(e, Estimate) else e
    if d["value"] is None:
        return "not estimated"

    def g(x: float | None, open_end: str) -> str:
        return open_end if x is None else f"{x:.4g}"

    return f"{d['value']:.4g} [{g(d['low'], '-inf')}, {g(d['high'], 'inf')}] {d['unit']}".rstrip()


def parameter_files(res: Identification, cfg: RigConfig, session: str) -> tuple[str, str]:
    """A rig config and an FSW parameter override with what the session identified, for the operator to review
    (rig config: rig.config.RigConfig.load; FSW: rig.em.fswparam.load_fswparam). What the session did not pin
    stays at the given config's value, with the reason in a comment."""
    head = (f"# Identified by `hil identify` from {session}; review before use. Values with their 95 % interval.\n"
            f"# Torques assume I_zz = {res.inertia_kgm2:.4g} kg m^2 (the rig config's); a different inertia scales "
            f"them all.\n")
    rig = [head, "[disturbances]"]
    ct = res.constant_torque
    base_r = cfg.disturbances.residual_torque_Nm
    rig.append(f"residual_torque_Nm = [{base_r[0]!r}, {base_r[1]!r}, {ct.value!r}]   # Z: {_fmt(ct)}"
               f"{'; ' + ct.note if ct.note else ''}")
    rw = res.random_walk
    rig.append(f"{'' if rw.identified else '# '}random_walk_Nm_per_sqrt_s = {rw.value!r}   # {_fmt(rw)}"
               f"{'; ' + rw.note if rw.note else ''}")
    st = res.stiffness
    if st.identified:
        rig += [f"yaw_stiffness_Nm_rad = {st.value!r}   # {_fmt(st)}",
                f"yaw_equilibrium_deg = {res.equilibrium_deg!r}"]
    else:
        rig.append(f"# yaw_stiffness_Nm_rad: {st.note}")
    mags = []
    for thr, unit in zip(res.thrusters, cfg.em.thrusters.units):
        eff, torque = thr["efficiency"], thr["torque_Nm"]
        rig += ["", f"[[em.thrusters.units]]   # thruster {thr['index']}: {_fmt(torque)}"
                    f"{'; ' + torque['note'] if torque['note'] else ''}"]
        value, max_thrust = unit.efficiency, unit.max_thrust_N
        if torque["identified"]:
            value = eff["value"]
            if value > 1.0:          # the config bounds efficiency to 1: a stronger thruster raises max_thrust_N
                value, max_thrust = 1.0, unit.max_thrust_N * eff["value"]
        for key in ("position_m", "direction", "misalignment_deg"):
            rig.append(f"{key} = {list(getattr(unit, key))!r}")
        rig += [f"max_thrust_N = {max_thrust!r}", f"tau_s = {unit.tau_s!r}",
                f"efficiency = {value!r}{'' if torque['identified'] else '   # not identified: as configured'}"]
        mags.append(abs(torque["value"]) if torque["identified"] else abs(thr["nominal_Nm"] * unit.efficiency))
    fsw = [head, "[thrusters]",
           "# The thrust allocation's torque per thruster at full command (N m), from the identified torques;",
           "# a thruster the session did not pin keeps the rig config's design torque.",
           f"torque_mag = {mags!r}"]
    return "\n".join(rig) + "\n", "\n".join(fsw) + "\n"


def write_parameter_files(res: Identification, cfg: RigConfig, session: Path, out_dir: Path) -> list[Path]:
    """Write `<session>.identified.rig.toml` and `.identified.fswparam.toml` into `out_dir`; an existing file is
    never replaced (a numbered name is taken instead)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for suffix, text in zip(("rig", "fswparam"), parameter_files(res, cfg, session.name)):
        path = unused_path(out_dir, lambda n: f"{session.stem}.identified{f'-{n}' if n else ''}.{suffix}.toml")
        with open(path, "x") as f:
            f.write(text)
        written.append(path)
    return written
