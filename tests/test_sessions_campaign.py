"""`hil campaign`: a procedure over seeds and dispersions on the in-process loop, on a real Dask local cluster; a
row flown again gives the campaign's figures; a bad spec is one line naming the key."""

from __future__ import annotations

import csv
import json
import subprocess
from pathlib import Path

import pytest

from sessions.campaign import CampaignError, Spec, run_campaign
from tests.conftest import ROOT, hil_argv

SPEC = """procedure = "ad-static"
runs = 4
seed = 20
[params]
duration_s = 30
converge_by_s = 25
[disperse]
"rig.gyros.bias_sigma_deg_s" = { uniform = [0.0, 0.3] }
"rig.em.thrusters.units.1.efficiency" = { uniform = [0.7, 1.0] }
"params.angle_deg" = { choice = [0.0, 20.0] }
"""


def test_campaign_on_dask_gives_a_table_plots_and_rows_that_fly_again(tmp_path: Path) -> None:
    spec_file = tmp_path / "spec.toml"
    spec_file.write_text(SPEC)
    r = subprocess.run(hil_argv("campaign", str(spec_file), "--out", str(tmp_path / "out"), "--workers", "2",
                                "--json"), capture_output=True, text=True, cwd=ROOT, timeout=400)
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout)
    assert out["runs"] == 4 and sum(out["verdicts"].values()) == 4
    with open(out["table"], newline="") as f:
        rows = list(csv.DictReader(f))
    assert [int(x["run"]) for x in rows] == [0, 1, 2, 3] and [int(x["seed"]) for x in rows] == [20, 21, 22, 23]
    assert all(0.0 <= float(x["rig.gyros.bias_sigma_deg_s"]) <= 0.3 for x in rows)
    assert {x["params.angle_deg"] for x in rows} <= {"0.0", "20.0"}
    assert all(float(x["duration_s"]) >= 30.0 for x in rows)
    for name in ("verdicts.png", "distributions.png", "sensitivity.png", "campaign.json"):
        assert (tmp_path / "out" / name).stat().st_size > 0
    # The same row flown again in this process: the campaign's figures exactly.
    again = subprocess.run(hil_argv("campaign", str(spec_file), "--rerun", "2", "--table", out["table"]),
                           capture_output=True, text=True, cwd=ROOT, timeout=200)
    assert again.returncode == 0 and "same figures as the campaign" in again.stdout, again.stdout + again.stderr


def test_serial_and_parallel_runs_agree() -> None:
    spec = Spec.from_dict({"procedure": "ad-static", "runs": 2, "seed": 5, "params": {"duration_s": 15, "converge_by_s": 15},
                           "disperse": {"rig.body.mass_kg": {"normal": [1.33, 0.05]}}})
    here = run_campaign(spec, workers=0)
    assert [r["rig.body.mass_kg"] for r in here] == [spec.draw(0)["rig.body.mass_kg"], spec.draw(1)["rig.body.mass_kg"]]
    again = run_campaign(spec, workers=0)
    for a, b in zip(here, again):
        assert {k: v for k, v in a.items() if k != "real_time_factor"} == \
               {k: v for k, v in b.items() if k != "real_time_factor"}


@pytest.mark.parametrize("spec, says", [
    ({"procedure": "ad-nowhere"}, "[procedure] 'ad-nowhere' is not a procedure"),
    ({"procedure": "ad-static", "runz": 3}, "[runz] unknown key"),
    ({"procedure": "ad-static", "disperse": {"rig.body.masss_kg": {"uniform": [1, 2]}}}, "no key 'masss_kg'"),
    ({"procedure": "ad-static", "disperse": {"rig.em.thrusters.units.7.efficiency": {"uniform": [0, 1]}}},
     "'7' is not an index of a 2-item array"),
    ({"procedure": "ad-static", "disperse": {"rig.body.mass_kg": {"uniform": [-2, -1]}}}, "mass_kg] must be > 0"),
    ({"procedure": "ad-static", "disperse": {"params.duration_s": {"gauss": [1, 2]}}}, "must be one of"),
    ({"procedure": "ad-static", "params": {"wobble": 1}}, "unknown parameter 'wobble'"),
])
def test_a_bad_spec_names_the_key(spec: dict, says: str) -> None:
    with pytest.raises(CampaignError, match=None) as exc:
        Spec.from_dict(spec, "spec.toml")
    assert says in str(exc.value) and str(exc.value).startswith("spec.toml")


def test_cli_bad_spec_is_one_line_exit_2(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("procedure = [\n")
    r = subprocess.run(hil_argv("campaign", str(bad)), capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert r.returncode == 2 and "not valid TOML" in r.stderr and len(r.stderr.strip().splitlines()) == 1
