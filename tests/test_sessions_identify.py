"""`hil identify` against sessions flown by the rig's truth simulator with known torques: the fit recovers them
within 5 %, its intervals cover the truth at their stated rate over seeds, and it says what a session cannot pin."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from rig.config import RigConfig
from rig.em.fswparam import load_fswparam
from sessions.identify import identify, load_inputs, nominal_torques
from sessions.session_file import SessionFile
from tests.conftest import ROOT
from tests.identify_sessions import pulse_schedule, write_identify_session

# The sensors the fit does not use, sampled rarely: a 10-minute session is flown in about a second.
QUIET = {"sun_sensors": {"rate_hz": 0.01}, "gyros": {"rate_hz": 0.01}, "magnetometer": {"rate_hz": 0.01},
         "sim": {"truth_rate_hz": 10.0, "state_rate_hz": 0.1}}


def rig(**tables) -> RigConfig:
    data = {**QUIET, **tables}
    return RigConfig.from_dict(data)


def true_torques(cfg: RigConfig, scale: list[float]) -> list[float]:
    return [n * u.efficiency * s for n, u, s in zip(nominal_torques(cfg), cfg.em.thrusters.units, scale)]


def fit(path: Path, cfg: RigConfig):
    return identify(load_inputs(SessionFile.open(path)), cfg)


def test_thruster_torques_within_5_percent_from_ten_minutes_of_camera_angle(tmp_path: Path) -> None:
    """Default disturbances (random-walk torque), camera noise 0.05 deg, 2 % of frames lost, two gross outliers;
    thruster 0 at 85 % efficiency, thruster 1 weak (a fault halving its thrust from the start)."""
    cfg = rig(em={"thrusters": {"units": [{"direction": [0, 1, 0], "efficiency": 0.85}, {"direction": [0, -1, 0]}]}},
              faults=[{"target": "thruster/1", "kind": "weak", "value": 0.5, "start_s": 0.0}])
    write_identify_session(tmp_path / "s.mcap", 600, seed=11, cfg=cfg, outliers=2)
    res = fit(tmp_path / "s.mcap", cfg)
    for thr, want in zip(res.thrusters, true_torques(cfg, [1.0, 0.5])):
        got = thr["torque_Nm"]
        assert abs(got["value"] - want) < 0.05 * abs(want), (thr["index"], got, want)
        assert got["low"] <= want <= got["high"] and got["identified"], (thr["index"], got, want)
    assert math.isclose(res.thrusters[0]["efficiency"]["value"], 0.85, rel_tol=0.05)
    assert res.outliers == 2
    assert math.isclose(res.camera_noise_deg, 0.05, rel_tol=0.15)
    assert res.random_walk.low <= 5e-11 <= res.random_walk.high


def test_stiffness_and_constant_torque_are_recovered(tmp_path: Path) -> None:
    cfg = rig(disturbances={"yaw_stiffness_Nm_rad": 3e-7, "yaw_equilibrium_deg": 10.0,
                            "residual_torque_Nm": [0.0, 0.0, 2e-8]})
    sched = pulse_schedule(600, level=1.0, on_s=12.0, period_s=100.0)
    write_identify_session(tmp_path / "s.mcap", 600, seed=5, cfg=cfg, schedule=sched)
    res = fit(tmp_path / "s.mcap", cfg)
    assert res.stiffness.identified, res.stiffness
    assert res.stiffness.low <= 3e-7 <= res.stiffness.high
    assert abs(res.equilibrium_deg - 10.0) < 5.0
    assert res.constant_torque.low <= 2e-8 <= res.constant_torque.high
    for thr, want in zip(res.thrusters, true_torques(cfg, [1.0, 1.0])):
        assert abs(thr["torque_Nm"]["value"] - want) < 0.05 * abs(want)


def test_a_session_too_short_says_what_it_cannot_identify(tmp_path: Path) -> None:
    cfg = rig()
    write_identify_session(tmp_path / "s.mcap", 40, seed=2, cfg=cfg, schedule=[(5.0, [0.3, 0.0]), (6.0, [0.0, 0.0])])
    res = fit(tmp_path / "s.mcap", cfg)
    t0, t1 = res.thrusters
    assert not t0["torque_Nm"]["identified"] and "not excited" in t0["torque_Nm"]["note"]
    assert not t1["torque_Nm"]["identified"] and "0.00 full-thrust seconds" in t1["torque_Nm"]["note"]
    assert not res.stiffness.identified and "angle span" in res.stiffness.note, res.stiffness
    assert not res.random_walk.identified


def test_intervals_cover_the_truth_at_their_stated_rate_over_seeds(tmp_path: Path) -> None:
    """16 seeds x 2 thrusters, 95 % intervals: at least 27 of 32 must hold the configured torque (the chance of
    fewer, were the intervals honest, is under 1 %); honest intervals are also not much wider than the spread."""
    cfg = rig()
    want = true_torques(cfg, [1.0, 1.0])
    covered, errors = 0, []
    for seed in range(16):
        path = tmp_path / f"s{seed}.mcap"
        write_identify_session(path, 200, seed=100 + seed, cfg=cfg, schedule=pulse_schedule(200, on_s=4.0))
        res = fit(path, cfg)
        for thr, w in zip(res.thrusters, want):
            got = thr["torque_Nm"]
            covered += got["low"] <= w <= got["high"]
            errors.append((got["value"] - w) / got["std"])
    assert covered >= 27, covered
    rms_z = math.sqrt(sum(e * e for e in errors) / len(errors))
    assert 0.5 < rms_z < 1.5, rms_z


def test_cli_writes_json_report_and_parameter_files_it_never_replaces(tmp_path: Path) -> None:
    write_identify_session(tmp_path / "s.mcap", 150, seed=3, cfg=rig())
    args = [sys.executable, "-m", "bridge.cli", "identify", str(tmp_path / "s.mcap")]
    r = subprocess.run([*args, "--json", "--report", str(tmp_path / "rep")], capture_output=True, text=True, cwd=ROOT,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["identified_all_thrusters"] and len(out["parameter_files"]) == 2
    assert {p.name for p in (tmp_path / "rep").iterdir()} >= {"index.html", "residuals.png", "commands.png"}
    rig_file, fsw_file = map(Path, out["parameter_files"])
    loaded = RigConfig.load(rig_file)
    for unit, thr in zip(loaded.em.thrusters.units, out["thrusters"]):   # efficiency above 1 raises max_thrust_N
        assert unit.efficiency * unit.max_thrust_N / 2e-5 == pytest.approx(abs(thr["torque_Nm"]["value"]) / 1e-6)
    assert list(load_fswparam(fsw_file).thr_torque_mag) == pytest.approx(
        [abs(t["torque_Nm"]["value"]) for t in out["thrusters"]])
    again = subprocess.run(args, capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert again.returncode == 0 and rig_file.read_text() == rig_file.read_text()
    assert len(list(tmp_path.glob("s.identified*.rig.toml"))) == 2       # a second run takes a new name
    bad = tmp_path / "garbage.mcap"
    bad.write_bytes(b"\x00" * 100)
    r = subprocess.run([sys.executable, "-m", "bridge.cli", "identify", str(bad)], capture_output=True, text=True,
                       cwd=ROOT, timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
