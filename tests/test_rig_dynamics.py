"""Rigid-body propagation against physics: conservation laws and closed-form solutions."""
import math

import pytest

from rig.config import RigConfig
from bridge.attitude import quat_z, wrap, yaw
from rig.dynamics import RigidBody, dcm, to_body, to_lab
from rig.truth import TruthSim

# An asymmetric body with products of inertia, so torque-free motion is a genuine tumble.
INERTIA = ((2.0e-3, 1.0e-4, -5.0e-5), (1.0e-4, 2.4e-3, 8.0e-5), (-5.0e-5, 8.0e-5, 1.8e-3))


def _no_torque(q, w):
    return (0.0, 0.0, 0.0)


def test_torque_free_tumble_conserves_momentum_and_energy():
    body = RigidBody(INERTIA, testbed=False, q=(0.1, 0.2, 0.3, 0.9), w=(0.1, -0.05, 0.2))
    h0, e0 = body.angular_momentum_lab(), body.kinetic_energy()
    w0 = body.w
    for _ in range(100_000):   # 1000 s at 100 Hz
        body.step(0.01, _no_torque)
    h, e = body.angular_momentum_lab(), body.kinetic_energy()
    assert math.dist(h, h0) / math.hypot(*h0) < 1e-9
    assert abs(e - e0) / e0 < 1e-9
    assert math.dist(body.w, w0) > 1e-3      # it did tumble: body rates moved, lab momentum did not


@pytest.mark.parametrize("mode", ["testbed", "free"])
def test_constant_z_torque_gives_the_analytic_angle(mode):
    izz, tau, w0, a0 = 2.2e-3, 1.0e-6, 0.01, 0.3
    inertia = ((2.0e-3, 0.0, 0.0), (0.0, 2.1e-3, 0.0), (0.0, 0.0, izz))
    body = RigidBody(inertia, testbed=(mode == "testbed"), q=quat_z(a0), w=(0.0, 0.0, w0))
    for _ in range(20_000):    # 200 s
        body.step(0.01, lambda q, w: (0.0, 0.0, tau))
    t = 200.0
    assert body.w[2] == pytest.approx(w0 + tau / izz * t, rel=1e-12)
    expected = a0 + w0 * t + 0.5 * tau / izz * t * t    # 12.4 rad: two turns
    if mode == "testbed":
        assert body.angle == pytest.approx(expected, abs=1e-9)
    else:
        assert wrap(yaw(body.q) - expected) == pytest.approx(0.0, abs=1e-9)


def test_quaternion_convention_is_lab_to_sbf_scalar_last():
    # The body turned +90 deg about the vertical: the lab X axis is seen along SBF -Y.
    q = quat_z(math.pi / 2)
    assert to_body(q, (1.0, 0.0, 0.0)) == pytest.approx((0.0, -1.0, 0.0), abs=1e-15)
    assert to_lab(q, to_body(q, (0.3, -0.2, 0.9))) == pytest.approx((0.3, -0.2, 0.9), abs=1e-15)
    a = dcm((0.1, 0.2, 0.3, math.sqrt(1 - 0.14)))
    for r in range(3):
        for c in range(3):
            assert sum(a[r][k] * a[c][k] for k in range(3)) == pytest.approx(float(r == c), abs=1e-12)


def test_default_em_is_a_uniform_1u_cube():
    cfg = RigConfig()
    izz = cfg.body.inertia()[2][2]
    assert izz == pytest.approx(1.33 * 0.1 ** 2 / 6)          # 2.2e-3 kg m^2
    sim = TruthSim(cfg)
    full = sim.thrusters.geometry[0].full_torque_Nm
    assert full == pytest.approx((0.0, 0.0, 1.0e-6))            # 20 uN at 5 cm: 1 uN m about +Z
    assert sim.thrusters.geometry[1].full_torque_Nm == pytest.approx((0.0, 0.0, -1.0e-6))
    assert full[2] / izz == pytest.approx(4.5e-4, rel=0.01)      # not the thesis's 0.12 rad/s^2 (1.2.2)
