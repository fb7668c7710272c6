"""The gyro-driven estimators' attitude algebra against the rig's attitude matrix, and the filters against the
rig's own sensors: flown in-process on the truth simulator's readings through the FSW's sensor processing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bridge.attitude import attitude_error, quat_z
from rig.config import RigConfig
from rig.dynamics import dcm
from rig.em.computer import EmComputer
from rig.em.estimators import compose, make_estimator, small_rotation
from rig.em.fswparam import load_fswparam
from rig.em.sensor_processing import gnc_process_gyro, gnc_process_ss
from rig.em.triad import gnc_TRIAD
from rig.truth import TruthSim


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


@pytest.mark.parametrize("name", ["dmr", "mekf"])
def test_gyro_driven_filters_converge_on_a_rotating_em_with_biased_gyros(name: str) -> None:
    """The rig's ad-rotating set-up (5 deg/s, sun vector in at most a quarter of each turn, gyro turn-on bias):
    flown in-process, the FSW's processed sensors each cycle into the filter, started 120 deg off. They settle to
    the accuracy of the FSW's thresholded sun vector (about 1 deg RMS, 2.5 deg at worst: components below ss_thresh
    are zeroed) and hold the rate to the gyros' noise smoothed (0.14 deg/s per sample)."""
    cfg = RigConfig.from_dict({"initial": {"rate_deg_s": 5.0}})
    truth = TruthSim(cfg, seed=7)
    param = load_fswparam()
    em = EmComputer(param, cfg.em)
    est = make_estimator(name, quat_z(math.radians(120.0)), param.sunvec_actual, param.B_actual)
    errs, rate_errs, last = [], [], None
    while truth.t < 240.0:
        due = em.next_cycle_t()
        tick = truth.step()
        for r in tick.readings:
            if r.kind != "mag" and r.face not in em.latch.fitted:
                em.latch.inject(r.kind, r.face, r.value, True)
            else:
                em.latch.hardware(r.kind, r.face, r.value, r.t)
        if tick.t + 1e-9 < due:
            continue
        sun_raw, gyro_raw, mag = em.latch.read(due)
        em.cycle()
        valid, sun = gnc_process_ss(sun_raw, param, em.fsw.ss_channels)
        q_triad = gnc_TRIAD(mag, sun, param.B_actual, param.sunvec_actual) if valid else None
        q, w = est.cycle(0.0 if last is None else due - last, gnc_process_gyro(gyro_raw, param),
                         sun if valid else None, mag, q_triad)
        last = due
        errs.append(abs(math.degrees(attitude_error(q, np.array(truth.body.q)))))
        rate_errs.append(math.degrees(float(np.linalg.norm(w - np.array(truth.body.w)))))
    late = slice(len(errs) * 2 // 3, None)      # the last 80 s
    assert math.sqrt(np.mean(np.square(errs[late]))) < 1.5 and max(errs[late]) < 3.0, (name, max(errs[late]))
    assert max(rate_errs[late]) < 0.1, (name, max(rate_errs[late]))
