"""`hil resim` on a session the embedded testbed recorded (rig, virtual EM, link, recorder on the bus): the thesis
UKF re-run on the recorded registers reproduces the EM's live estimate, and the other estimators are judged on the
same cycles."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from bridge import free_loopback_port
from tests.conftest import ROOT, hil_argv


@pytest.fixture(scope="module")
def rotating_session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("resim")
    session = out / "rot.mcap"
    # no camera: the re-run reads the EM's registers and judges against the simulator's own truth (sim/truth)
    r = subprocess.run(hil_argv("run", "ad-rotating", "--fast", "--no-camera", "--seed", "3",
                                "--param", "duration_s=40", "--param", "converge_by_s=40",
                                "--out", str(session), "--recordings", str(out),
                                "--rendezvous", f"tcp/127.0.0.1:{free_loopback_port()}"),
                       capture_output=True, text=True, cwd=ROOT, timeout=400)
    assert session.exists(), r.stdout[-2000:] + r.stderr[-2000:]
    return session


def test_ukf_rerun_reproduces_the_recorded_estimate_and_others_are_judged(rotating_session: Path,
                                                                          tmp_path: Path) -> None:
    r = subprocess.run(hil_argv("resim", str(rotating_session), "--estimator", "ukf,dmr", "--estimator", "mekf",
                                "--json", "--plot", str(tmp_path / "resim.png")),
                       capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["procedure"] == "ad-rotating" and out["cycles"] >= 60  # duration_s counts from the filter's start
    # The telemetry carries the estimate at 3e-5 per quaternion element (0.004 deg) and rates at 1.5e-5 rad/s.
    assert out["ukf"]["vs_live"]["attitude_deg_max"] < 0.01
    assert out["ukf"]["vs_live"]["rate_deg_s_max"] < 0.002
    # The listing's filter may go NaN (TRIAD at 180 deg): the EM then sends no estimate, the re-run compares where
    # it did; that cycle's sensor record is lost with it (its TLM_MEASUREMENT is NaN), so the re-run goes on.
    assert 0 < out["live"]["estimates"] <= out["ukf"]["estimates"]
    if out["live"]["estimates"] == out["live"]["cycles"]:
        assert out["ukf"]["attitude_error_deg_rms"] == pytest.approx(out["live"]["attitude_error_deg_rms"], rel=0.01)
    assert out["truth"] == "simulation"
    for name in ("dmr", "mekf"):
        assert out[name]["verdict"] in ("pass", "fail") and out[name]["attitude_error_deg_final"] < 10.0
    assert (tmp_path / "resim.png").stat().st_size > 10_000


def test_resim_refuses_what_it_cannot_use(rotating_session: Path, tmp_path: Path) -> None:
    r = subprocess.run(hil_argv("resim", str(rotating_session), "--estimator", "kalman9000"),
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 2 and "unknown estimator 'kalman9000'" in r.stderr and "Traceback" not in r.stderr
    empty = tmp_path / "no-em.mcap"
    from tests.identify_sessions import write_identify_session
    write_identify_session(empty, 20, seed=1)
    r = subprocess.run(hil_argv("resim", str(empty), "--estimator", "ukf"), capture_output=True, text=True,
                       cwd=ROOT, timeout=120)
    assert r.returncode == 2 and "FSW cycle" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_the_embedded_testbed_logs_the_raw_link_beside_the_session(rotating_session: Path) -> None:
    """The virtual EM's in-process link writes the session's CAN log too (candump format, both directions), which
    `hil link --replay` takes back in (tests/test_link_can_log.py)."""
    from fsw_link.can_log import read_log, session_log_path
    from fsw_link.stats import LinkStats

    log = session_log_path(rotating_session)
    lines = log.read_text().splitlines()
    assert any(line.endswith(" R") for line in lines) and any(line.endswith(" T") for line in lines), lines[:3]
    bad: list[str] = []
    assert len(list(read_log(log, LinkStats(), lambda _n, line: bad.append(line)))) == len(lines) and not bad
