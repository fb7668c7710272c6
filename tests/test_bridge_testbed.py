"""The testbed config: the shipped example loads, and a malformed one names the file and the key."""

from pathlib import Path

import pytest

from bridge.testbed import TestbedConfig
from bridge.testbed import TestbedConfigError as ConfigError
from conftest import ROOT


def test_example_config_loads() -> None:
    cfg = TestbedConfig.load(ROOT / "bridge" / "testbed.example.toml")
    assert cfg.rig == "chamberA" and cfg.em_link == "can:socketcan:can0"
    assert cfg.routing.modes["truth"] == "auto" and cfg.routing.modes["sun/0"] == "sim"
    names = [s.name for s in cfg.specs(Path("x.mcap"))]
    assert "link" in names and "em" not in names
    link = next(s for s in cfg.specs(Path("x.mcap")) if s.name == "link")
    assert link.argv == ["link", "--can", "socketcan:can0", "--fresh-s", "1.0", "--session", "x.mcap"]  # CAN log beside
    # The chamber: a real gauge as its own node, the chamber channel on hardware, the interlock's limit to the router
    gauge = next(s for s in cfg.specs(Path("x.mcap")) if s.name == "gauge")
    assert gauge.argv == ["chamber", "gauge", "--port", "/dev/ttyUSB1"]
    assert cfg.routing.modes["chamber"] == "hw" and cfg.routing.interlock.limit_pa == 1.0e-2
    route = next(s for s in cfg.specs(Path("x.mcap")) if s.name == "route")
    assert route.argv[route.argv.index("--limit-pa") + 1] == "0.01" and "chamber=hw" in route.argv
    assert "gauge" not in [s.name for s in TestbedConfig().specs(Path("x.mcap"))]  # simulated chamber: no gauge node


@pytest.mark.parametrize("text, words", [
    ('rig = 3', ["rig", "str"]),
    ('[sources]\n"sun/9" = "auto"', ["sun/9"]),
    ('[sources]\ntruth = "camera"', ["truth", "camera"]),
    ('[nodes]\nrun = ["rig", "toaster"]', ["toaster"]),
    ('bogus = 1', ["bogus"]),
    ('rig = [', ["TOML"]),
    ('[chamber]\nlimit_pa = -1.0', ["chamber", "limit_pa"]),
    ('[chamber]\nfresh_s = "soon"', ["chamber.fresh_s"]),
])
def test_malformed_config_names_key(tmp_path: Path, text: str, words: list[str]) -> None:
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ConfigError) as err:
        TestbedConfig.load(f)
    assert str(f) in str(err.value)
    for w in words:
        assert w in str(err.value)
