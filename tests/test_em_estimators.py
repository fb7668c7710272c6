"""The gyro-driven estimators' attitude algebra against the rig's attitude matrix, the photodiode model, and dmr
flown as the FSW's attitude-determination task (`hil em --estimator`) in-process on the truth simulator."""

from __future__ import annotations

import math
import tempfile
from functools import partial
from pathlib import Path

import numpy as np

from bridge.attitude import attitude_error, quat_z
from rig.config import RigConfig
from rig.dynamics import dcm
from rig.em.computer import EmComputer
from rig.em.estimator_task import EstimatorTask
from rig.em.estimators import EstimatorParam, SunPhotodiodes, compose, small_rotation
from rig.em.fsw import tsat_gnc
from rig.em.fswparam import load_fswparam
from rig.em.sim_loop import fly
from rig.truth import TruthSim
from sessions.embedded import write_setup
from sessions.procedures import PROCEDURES


def random_quat(rng: np.random.Generator) -> np.ndarray:
    q = rng.standard_normal(4)
    return q / np.linalg.norm(q)


def test_compose_is_the_product_of_attitude_matrices() -> None:
    rng = np.random.default_rng(0)
    for _ in range(200):
        p, q = random_quat(rng), random_quat(rng)
        assert np.allclose(np.array(dcm(tuple(compose(p, q)))), np.array(dcm(tuple(p))) @ np.array(dcm(tuple(q))))


def test_small_rotation_turns_the_body_about_its_own_axis() -> None:
    """A body turned by +a about SBF-Z from the identity is the rig's quaternion about Z, and a body-frame rotation
    vector composes on the left."""
    a = math.radians(37.0)
    assert np.allclose(small_rotation(np.array([0.0, 0.0, a])), quat_z(a))
    q = random_quat(np.random.default_rng(1))
    v = np.array([0.01, -0.02, 0.03])
    ahead = compose(small_rotation(v), q)
    assert np.allclose(np.array(dcm(tuple(ahead))), (np.eye(3) - np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]],
                                                                            [-v[1], v[0], 0]])) @
                       np.array(dcm(tuple(q))), atol=2e-3)


def fly_ad_rotating(estimator: str, inject: bool, seed: int = 3, duration_s: float = 300.0
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ad-rotating set-up of the embedded testbed (5 deg/s, the filter booted from the estimate the seed
    draws), flown in-process with `estimator` as the FSW's attitude-determination task (`hil em --estimator`):
    per cycle its time, attitude error (deg, NaN: no estimate) and rate error (deg/s) against the truth."""
    with tempfile.TemporaryDirectory() as tmp:
        rig, em_args = write_setup(PROCEDURES["ad-rotating"], {}, Path(tmp), seed)
        cfg, param = RigConfig.load(rig), load_fswparam(em_args[1])
    flight = tsat_gnc if estimator == "ukf" else partial(tsat_gnc, determine=EstimatorTask(
        estimator, param, cfg.em, cfg.lamp.distance_m, 0.5 * cfg.body.size_m))
    truth, em = TruthSim(cfg, seed=seed), EmComputer(param, cfg.em, flight=flight)
    rows: list[tuple[float, float, float]] = []
    log = fly(truth, em, duration_s, inject_missing=inject, on_cycle=lambda: rows.append(
        (truth.t, float(np.degrees(abs(attitude_error(em.fsw.att_quat, np.array(truth.body.q))))),
         float(np.degrees(np.linalg.norm(em.fsw.body_rates - np.array(truth.body.w)))))))
    assert log.t.size == len(rows)
    a = np.array(rows)
    return a[:, 0], a[:, 1], a[:, 2]


def test_dmr_flown_as_the_fsw_task_passes_ad_rotating_where_the_thesis_ukf_fails() -> None:
    """Thesis 5.2.3 turned around, in-process, the missing faces injected as on the embedded testbed: the listing's
    UKF goes NaN the first time the EM passes 180 deg with one face lit (TRIAD's 4 q4 division) and never comes
    back; dmr (photodiode model, gyro bias, the rate a state) holds < 1 deg and < 0.05 deg/s from well before the
    procedure's 200 s (ad-rotating's criteria: every estimate from then on)."""
    t, att, rate = fly_ad_rotating("ukf", inject=True, duration_s=100.0)
    assert np.isnan(att[-1]) and np.isnan(att).mean() > 0.5
    t, att, rate = fly_ad_rotating("dmr", inject=True)
    late = t >= 200.0
    assert np.all(att[late] < 1.0) and np.all(rate[late] < 0.05), (att[late].max(), rate[late].max())


def test_dmr_on_the_em_alone_converges_where_every_filter_was_90_deg_off() -> None:
    """The EM's own sensors only (faces 2, 3, 4: no injection): a sun direction only while faces 3 and 4 are
    both lit, a quarter of each turn. The listing's UKF stays tens of degrees off (it trusts the thresholded sun
    vector of one lit face, snapped to its normal: tests/test_em_closed_loop_sim.py
    test_constant_rotation_with_em_sensors_does_not_converge); dmr, which reads a direction only where two read
    faces are lit, ends within a few degrees and at the gyros' rate."""
    t, att, rate = fly_ad_rotating("dmr", inject=False, duration_s=200.0)
    assert np.median(att[t > 100.0]) < 3.0 and np.max(rate[t > 100.0]) < 0.1, (np.median(att[t > 100.0]),
                                                                               np.max(rate[t > 100.0]))


def test_the_photodiode_model_cancels_the_lamp_gain_and_reads_no_azimuth_from_one_face() -> None:
    """The dmr measurement is a direction: the same for any lamp intensity; with one lit face among unread
    neighbours its prediction does not move with the azimuth (no information), with two it does."""
    sun = SunPhotodiodes(np.array([-1.0, 0.0, 0.0]), 0.05, EstimatorParam())
    q, still, none = quat_z(math.radians(30.0)), np.zeros(3), np.zeros(6, bool)
    all_faces = np.ones(6, bool)
    g = sun.signals(q)[0]
    for c in (20.0, 42.0, 400.0):
        y, _r = sun.measurement(12.0 + c * g / g.max(), all_faces, q)
        assert np.allclose(y, sun.direction(q, still, all_faces, none), atol=1e-9)
    only_3 = np.zeros(6, bool)
    only_3[3] = True
    q20 = quat_z(math.radians(20.0))
    assert np.allclose(sun.direction(q, still, only_3, none), sun.direction(q20, still, only_3, none))
    assert not np.allclose(sun.direction(q, still, all_faces, none), sun.direction(q20, still, all_faces, none))
