"""Starting the embedded simulated testbed in a procedure's initial condition.

On the real rig the operator sets the EM up (spins it, turns it to the start angle, boots its FSW) and the
procedure waits for it. In simulation the rig is simply started there: a rig config with the procedure's [initial]
state and lamp azimuth (and the synthetic camera on, so the vision encoder has frames), and an FSW parameter file
that boots the virtual EM with its control law off, so nothing fires before the procedure says so (the thesis FSW
boots with control on, which would start nulling a spin before the test), and, for the attitude-determination
procedures, with the arbitrary initial estimate the filter must converge from (5.2.1; `initial_estimate`).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

from sessions.procedures import PROCEDURES, Procedure


def write_setup(procedure: Procedure, params: dict[str, Any], folder: Path, seed: int = 1, fsw: str = "python",
                fixes: Iterable[str] = ()) -> tuple[Path, list[str]]:
    """Write the rig config and FSW parameters of `procedure` into `folder`; returns the rig config path and the
    virtual EM's extra arguments (for bridge.testbed.TestbedConfig's `rig_config` and `em_args`). `seed` draws the
    initial estimate (the simulation's seed); `fsw` is the flight code (`hil em --fsw`), `fixes` the departures
    from the listing to put in force (rig/em/fswparam.toml [departures]; python only)."""
    p = procedure.resolve(params)
    ini = procedure.initial(p)
    folder.mkdir(parents=True, exist_ok=True)
    rig = folder / f"{procedure.name}.rig.toml"
    rig.write_text(f"# {procedure.name}: the initial condition of the procedure (sessions/embedded.py)\n"
                   f"[initial]\nangle_deg = {ini.angle_deg!r}\nrate_deg_s = {ini.rate_deg_s!r}\n\n"
                   f"[lamp]\nazimuth_deg = {ini.lamp_azimuth_deg!r}\n\n"
                   "# the synthetic camera feeds the vision encoder, as in the embedded testbed (defaults)\n"
                   "[camera]\n")
    text = "# the virtual EM boots with its control law off; the procedure turns it on\n[cycle]\ncontrol_enabled = false\n"
    estimate = getattr(procedure, "initial_estimate", None)
    if estimate is not None:
        q0, w0 = estimate(p, seed)
        text += ("\n# the filter's arbitrary initial estimate (thesis 5.2.1), drawn from the seed unless given\n"
                 f"[ukf]\natt_quat0 = {[float(x) for x in q0]!r}\nbody_rates0 = {[float(x) for x in w0]!r}\n")
    fixes = sorted(fixes)
    if fixes:
        text += "\n# departures from the Appendix A listing in force\n[departures]\n" + "".join(
            f"{name} = true\n" for name in fixes)
    fswparam = folder / f"{procedure.name}.fswparam.toml"
    fswparam.write_text(text)
    return rig, ["--fswparam", str(fswparam), *(["--fsw", fsw] if fsw != "python" else [])]


def procedure_setup(name: str, params: dict[str, Any], folder: Path, seed: int = 1) -> tuple[Path, list[str]]:
    """`write_setup` by procedure name: the hook `hil demo --procedure` reaches through the `tsat_hil.testbed`
    entry point (the launcher lives in bridge/, which imports nothing above it). LookupError names the choices."""
    if name not in PROCEDURES:
        raise LookupError(f"no procedure {name!r}; `hil procedures` lists: {', '.join(PROCEDURES)}")
    return write_setup(PROCEDURES[name], params, folder, seed)
