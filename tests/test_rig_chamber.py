"""The simulated vacuum chamber (rig/chamber.py): its pump-down follows the gas balance, a leak and a vent raise the
pressure as they should, the gauge's faults do what they say, and the config refuses what makes no sense."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rig.config import ConfigError, RigConfig
from rig.faults import Fault
from rig.truth import TruthSim


def sim(**chamber) -> TruthSim:
    return TruthSim(RigConfig.from_dict({"chamber": chamber}), seed=2)


def test_pumped_down_start_and_the_pump_down_from_atmosphere():
    s = sim()
    c = s.chamber.cfg
    assert s.chamber.pressure_pa == pytest.approx(c.base_pa + c.outgassing_pa_m3_s / c.pump_speed_m3_s)  # 4.1e-4
    v = sim(start="vented", volume_m3=0.05)
    assert v.chamber.pressure_pa == 101325.0
    v.run(10.0)
    # Roughing, V dP/dt = -S P (+ small loads): P(t) = P0 exp(-S t / V), exactly, whatever the step
    assert v.chamber.pressure_pa == pytest.approx(101325.0 * math.exp(-0.01 * 10.0 / 0.05), rel=1e-3)


def test_a_leak_and_a_vent():
    s = sim()
    s.inject(Fault("chamber", "leak", 0.0, math.inf, 2.5e-3))  # 2.5e-3 Pa m^3/s on a 0.25 m^3/s turbo: +1e-2 Pa
    s.run(30.0)  # 60 time constants of V/S = 2 s
    assert s.chamber.pressure_pa == pytest.approx(4.1e-4 + 1.0e-2, rel=1e-6)
    s.inject(Fault("chamber", "vent", s.t, math.inf, 0.0))  # the config's 1 L/s valve
    before = s.chamber.pressure_pa
    s.run(1.0)
    assert 190.0 < s.chamber.pressure_pa - before < 203.0  # C P_atm / V = 203 Pa/s, less what the pumps take
    gauge = [t.gauge for t in s.run(0.5) if t.gauge is not None]
    assert len(gauge) == 5 and all(g.status == "ok" and g.pressure_pa > 100.0 for g in gauge)  # 10 Hz


def test_the_gauge_faults():
    s = sim(gauge_noise=0.0)
    s.inject(Fault("gauge", "stuck", 1.0, 2.0))
    s.inject(Fault("gauge", "noise", 2.0, 3.0, 0.5))
    s.inject(Fault("gauge", "dead", 3.0, 4.0))
    s.inject(Fault("gauge", "bias", 4.0, 5.0, 1.0))
    s.inject(Fault("chamber", "vent", 1.0, 1.5))
    read = {round(t.t, 2): t.gauge for t in s.run(5.0) if t.gauge is not None}
    assert read[0.5].pressure_pa == pytest.approx(4.1e-4)
    stuck = {read[round(1.0 + 0.1 * k, 2)].pressure_pa for k in range(10)}
    assert len(stuck) == 1 and stuck.pop() == pytest.approx(4.1e-4) and read[1.9].true_pa > 50.0  # while it vented
    noisy = np.array([read[round(2.0 + 0.1 * k, 2)].pressure_pa / read[round(2.0 + 0.1 * k, 2)].true_pa
                      for k in range(10)])
    assert 0.1 < noisy.std() < 1.0
    assert all(read[round(3.0 + 0.1 * k, 2)].status == "sensor_error"
               and read[round(3.0 + 0.1 * k, 2)].pressure_pa is None for k in range(10))
    assert read[4.5].pressure_pa == pytest.approx(read[4.5].true_pa + 1.0)
    low = sim(gauge_min_pa=1e-3).chamber.read(0.0)
    assert (low.status, low.pressure_pa) == ("underrange", 1e-3)


@pytest.mark.parametrize("table, key", [({"volume_m3": 0.0}, "volume_m3"), ({"start": "half"}, "start"),
                                        ({"gauge_min_pa": 2.0, "gauge_max_pa": 1.0}, "gauge_max_pa")])
def test_the_config_refuses_nonsense(table, key):
    with pytest.raises(ConfigError) as err:
        RigConfig.from_dict({"chamber": table}, "rig.toml")
    assert key in str(err.value) and "rig.toml" in str(err.value)
    with pytest.raises(ValueError):
        TruthSim().inject(Fault("chamber", "stuck", 0.0))  # a gauge's kind on the chamber
