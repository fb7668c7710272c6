"""The layer contract of pyproject.toml ([tool.importlinter]): the testbed keeps it, and the same contract catches an
upward import (shown on a fixture tree of the six packages, where bridge imports sessions)."""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("bridge", "rig", "vision", "fsw_link", "sessions", "dashboard")


def lint_imports(cwd: Path, pythonpath: Path) -> subprocess.CompletedProcess:
    """`lint-imports` on the config in `cwd`, resolving the packages from `pythonpath` only."""
    env = {**os.environ, "PYTHONPATH": str(pythonpath)}
    code = "from importlinter.cli import lint_imports_command; lint_imports_command()"
    return subprocess.run([sys.executable, "-c", code, "--no-cache", "--no-logo"], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)


def test_the_testbed_keeps_its_layers() -> None:
    out = lint_imports(ROOT, ROOT)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "1 kept, 0 broken" in out.stdout


def _fixture(tmp_path: Path, upward: bool) -> Path:
    """The six packages, each importing the one below it as the testbed does, and optionally bridge -> sessions."""
    tmp_path.mkdir()
    for pkg in PACKAGES:
        (tmp_path / pkg).mkdir()
        (tmp_path / pkg / "__init__.py").write_text("")
    (tmp_path / "bridge" / "node.py").write_text("")
    (tmp_path / "fsw_link" / "link.py").write_text("import bridge.node\n")
    (tmp_path / "vision" / "node.py").write_text("import bridge.node\n")
    (tmp_path / "rig" / "cli.py").write_text("import fsw_link.link\n")
    (tmp_path / "sessions" / "embedded.py").write_text("import rig.cli\nimport vision.node\n")
    (tmp_path / "dashboard" / "app.py").write_text("import rig.cli\n")
    cli = "import bridge.node\n" + ("from sessions import embedded  # upward: the base reaching for procedures\n"
                                    if upward else "")
    (tmp_path / "bridge" / "cli.py").write_text(cli)
    doc = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    contract = doc["contracts"][0]
    (tmp_path / ".importlinter").write_text(
        "[importlinter]\nroot_packages =\n" + "".join(f"    {p}\n" for p in doc["root_packages"])
        + f"\n[importlinter:contract:{contract['id']}]\nname = {contract['name']}\ntype = {contract['type']}\n"
        + "layers =\n" + "".join(f"    {layer}\n" for layer in contract["layers"]))
    return tmp_path


def test_the_contract_fails_on_an_upward_import(tmp_path: Path) -> None:
    ok = lint_imports(_fixture(tmp_path / "ok", upward=False), tmp_path / "ok")
    assert ok.returncode == 0, ok.stdout + ok.stderr
    bad = lint_imports(_fixture(tmp_path / "bad", upward=True), tmp_path / "bad")
    assert bad.returncode == 1, bad.stdout + bad.stderr
    assert "bridge is not allowed to import sessions" in bad.stdout
    assert "bridge.cli -> sessions.embedded" in bad.stdout
