"""Starting the embedded simulated testbed in a procedure's initial condition.

On the real rig the operator sets the EM up (spins it, turns it to the start angle) and the procedure waits for it.
In simulation the rig is simply started there: a rig config with the procedure's [initial] state and lamp
azimuth (and the synthetic camera on, so the vision encoder has frames), and an FSW parameter file that boots the virtual EM with its control law off, so nothing fires before the
procedure says so (the thesis FSW boots with control on, which would start nulling a spin before the test).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from sessions.procedures import PROCEDURES, Procedure


def write_setup(procedure: Procedure, params: dict[str, Any], folder: Path) -> tuple[Path, list[str]]:
    """Write the rig config and FSW parameters of `procedure` into `folder`; returns the rig config path and the
    virtual EM's extra arguments (for bridge.testbed.TestbedConfig's `rig_config` and `em_args`)."""
    ini = procedure.initial(procedure.resolve(params))
    folder.mkdir(parents=True, exist_ok=True)
    rig = folder / f"{procedure.name}.rig.toml"
    rig.write_text(f"# {procedure.name}: the initial condition of the procedure (sessions/embedded.py)\n"
                   f"[initial]\nangle_deg = {ini.angle_deg!r}\nrate_deg_s = {ini.rate_deg_s!r}\n\n"
                   f"[lamp]\nazimuth_deg = {ini.lamp_azimuth_deg!r}\n\n"
                   "# the synthetic camera feeds the vision encoder, as in the embedded testbed (defaults)\n"
                   "[camera]\n")
    fsw = folder / f"{procedure.name}.fswparam.toml"
    fsw.write_text("# the virtual EM boots with its control law off; the procedure turns it on\n"
                   "[cycle]\ncontrol_enabled = false\n")
    return rig, ["--fswparam", str(fsw)]


def procedure_setup(name: str, params: dict[str, Any], folder: Path) -> tuple[Path, list[str]]:
    """`write_setup` by procedure name: the hook `hil demo --procedure` reaches through the `tsat_hil.testbed`
    entry point (the launcher lives in bridge/, which imports nothing above it). LookupError names the choices."""
    if name not in PROCEDURES:
        raise LookupError(f"no procedure {name!r}; `hil procedures` lists: {', '.join(PROCEDURES)}")
    return write_setup(PROCEDURES[name], params, folder)
