"""Guidance (A.4): the time-tagged ground-command table (fswcmd, A.7) and fsw_gnd_cmd (A.4.5).

Command numbers: 1 THRUSTLEVEL (int arg thruster, dubarg1 level 0..1) and 2 ATT_QUAT (dubargs q1..q4, scalar last)
are the C listing's. Added, because the thesis's procedures need them and Table 4.1 already commands body rates:
3 BODY_RATES (dubargs wx, wy, wz in rad/s), 4 CONTROL (int arg 1 = run the control law, 0 = hold the
ground-commanded thrust levels) and 5 ESTIMATOR (int arg: use_attitude_kf 1/0). The link dictionary
(fsw_link/tsat.dbc) carries the same numbers.

Two file formats are read:
- the thesis's fswcmd table: whitespace-separated records ``label time num intarg d1 d2 d3 d4``. Like the C's
  ``fscanf`` loop, a record may wrap over lines (the thesis's own sample does).
- a readable TOML script, one ``[[command]]`` per entry with ``time`` and exactly one of
  ``thrust = {thruster = 0, level = 0.5}``, ``att_quat = [q1, q2, q3, q4]``, ``body_rates = [wx, wy, wz]``,
  ``control = true``, ``estimator = false``.
Times are FSW mission time (seconds since the FSW started), as ``fsw->time``.
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .fswparam import FswConfigError, FswParam
from .state import FswState

THRUSTLEVEL, ATT_QUAT, BODY_RATES, CONTROL, ESTIMATOR = 1, 2, 3, 4, 5
COMMAND_NAMES = {THRUSTLEVEL: "thrust", ATT_QUAT: "att_quat", BODY_RATES: "body_rates", CONTROL: "control",
                 ESTIMATOR: "estimator"}


@dataclass(frozen=True)
class GroundCommand:
    time: float  # FSW mission time at which it executes, s
    num: int
    intarg: int = 0
    dubargs: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    label: str = ""


class CommandTable:
    """The ground_cmd_* arrays of fswstate with their executed flags; commands can be appended while running."""

    def __init__(self, commands: list[GroundCommand] | None = None) -> None:
        self.commands: list[GroundCommand] = list(commands or [])
        self.executed: list[bool] = [False] * len(self.commands)

    def add(self, cmd: GroundCommand) -> None:
        self.commands.append(cmd)
        self.executed.append(False)

    def __len__(self) -> int:
        return len(self.commands)


def check_command(cmd: GroundCommand, param: FswParam | None, where: str) -> GroundCommand:
    """The command, if the FSW can execute it; else FswConfigError naming ``where`` (files and link alike)."""
    if cmd.num not in COMMAND_NAMES:
        raise FswConfigError(f"{where}: unknown command number {cmd.num} (known: {sorted(COMMAND_NAMES)})")
    if not np.isfinite(cmd.time) or not all(np.isfinite(cmd.dubargs)):
        raise FswConfigError(f"{where}: non-finite time or argument")
    if cmd.num == THRUSTLEVEL:
        if param is not None and not 0 <= cmd.intarg < param.num_thr:
            raise FswConfigError(f"{where}: thruster {cmd.intarg} does not exist (0..{param.num_thr - 1})")
        if not 0.0 <= cmd.dubargs[0] <= 1.0:
            raise FswConfigError(f"{where}: thrust level {cmd.dubargs[0]} outside 0..1")
    if cmd.num == ATT_QUAT and np.linalg.norm(cmd.dubargs) < 0.5:
        raise FswConfigError(f"{where}: attitude quaternion {cmd.dubargs} is not near unit length")
    if cmd.num in (CONTROL, ESTIMATOR) and cmd.intarg not in (0, 1):
        raise FswConfigError(f"{where}: {COMMAND_NAMES[cmd.num]} flag must be 0 or 1, got {cmd.intarg}")
    return cmd


def read_fswcmd(text: str, name: str = "<fswcmd>", param: FswParam | None = None) -> list[GroundCommand]:
    """Parse the thesis's fswcmd table (A.7.1): records of 8 whitespace-separated tokens."""
    tokens = text.split()
    if len(tokens) % 8:
        raise FswConfigError(f"{name}: {len(tokens)} tokens is not a whole number of 8-token records "
                             "(label time num intarg d1 d2 d3 d4)")
    out = []
    for r in range(len(tokens) // 8):
        rec = tokens[8 * r:8 * r + 8]
        where = f"{name}: record {r + 1} ({rec[0]})"
        try:
            cmd = GroundCommand(float(rec[1]), int(rec[2]), int(rec[3]), tuple(float(v) for v in rec[4:8]), rec[0])
        except ValueError:
            raise FswConfigError(f"{where}: expected 'label time num intarg d1 d2 d3 d4', got {' '.join(rec)!r}") \
                from None
        out.append(check_command(cmd, param, where))
    return out


def _script_command(entry: Any, where: str) -> GroundCommand:
    if not isinstance(entry, dict) or "time" not in entry:
        raise FswConfigError(f"{where}: each [[command]] needs a time")
    t = entry["time"]
    if isinstance(t, bool) or not isinstance(t, (int, float)):
        raise FswConfigError(f"{where}.time: expected a number, got {t!r}")
    actions = [k for k in entry if k != "time"]
    if len(actions) != 1 or actions[0] not in COMMAND_NAMES.values():
        raise FswConfigError(f"{where}: expected exactly one of {sorted(COMMAND_NAMES.values())}, got {actions}")
    key = actions[0]
    val = entry[key]
    try:
        if key == "thrust":
            return GroundCommand(float(t), THRUSTLEVEL, int(val["thruster"]), (float(val["level"]), 0.0, 0.0, 0.0), key)
        if key == "att_quat":
            if len(val) != 4:
                raise ValueError
            return GroundCommand(float(t), ATT_QUAT, 0, tuple(float(v) for v in val), key)
        if key == "body_rates":
            if len(val) != 3:
                raise ValueError
            return GroundCommand(float(t), BODY_RATES, 0, (*(float(v) for v in val), 0.0), key)
        if not isinstance(val, bool):
            raise ValueError
        return GroundCommand(float(t), CONTROL if key == "control" else ESTIMATOR, int(val), (0.0, 0.0, 0.0, 0.0), key)
    except (TypeError, ValueError, KeyError):
        raise FswConfigError(f"{where}.{key}: malformed value {val!r}") from None


def load_command_script(path: str | Path, param: FswParam | None = None) -> list[GroundCommand]:
    """Read a ground-command file: ``*.toml`` as the readable script, anything else as the thesis's fswcmd table."""
    path = Path(path)
    try:
        if path.suffix != ".toml":
            return read_fswcmd(path.read_text(), str(path), param)
        with open(path, "rb") as f:
            doc = tomllib.load(f)
    except OSError as exc:
        raise FswConfigError(f"{path}: cannot read: {exc.strerror}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise FswConfigError(f"{path}: not valid TOML: {exc}") from None
    extra = set(doc) - {"command"}
    if extra:
        raise FswConfigError(f"{path}: {sorted(extra)[0]}: unknown key (expected [[command]] entries)")
    entries = doc.get("command", [])
    if not isinstance(entries, list):
        raise FswConfigError(f"{path}: command: expected [[command]] entries")
    return [check_command(_script_command(e, f"{path}: command[{i}]"), param, f"{path}: command[{i}]")
            for i, e in enumerate(entries)]


def fsw_gnd_cmd(fsw: FswState, table: CommandTable, param: FswParam) -> list[GroundCommand]:
    """Execute every not-yet-executed command whose time has come (C: ``time + eps >= cmd_time``; the pseudocode's
    "greater than" is a slip). Returns the commands executed this cycle, in table order."""
    done = []
    for i, cmd in enumerate(table.commands):
        if table.executed[i] or fsw.time + param.eps < cmd.time:
            continue
        if cmd.num == THRUSTLEVEL:
            fsw.thr_cmd[cmd.intarg] = cmd.dubargs[0]
        elif cmd.num == ATT_QUAT:
            q = np.array(cmd.dubargs)  # the listing copies it raw; departure normalise_att_quat_cmd normalises it
            fsw.att_quat_cmd = q / np.linalg.norm(q) if param.fix("normalise_att_quat_cmd") else q
        elif cmd.num == BODY_RATES:
            fsw.body_rates_cmd = np.array(cmd.dubargs[:3])
        elif cmd.num == CONTROL:
            fsw.control_enabled = bool(cmd.intarg)
        elif cmd.num == ESTIMATOR:
            fsw.use_attitude_kf = bool(cmd.intarg)
        table.executed[i] = True
        done.append(cmd)
    return done


def gnc_guidance(fsw: FswState, table: CommandTable, param: FswParam) -> list[GroundCommand]:
    """Guidance task (A.4.2): for the testbed, only ground commands."""
    return fsw_gnd_cmd(fsw, table, param)
