"""How `hil` finds its subcommands, and the options every node command shares.

The base imports nothing above it: each package announces its subcommands as entry points of the group
`tsat_hil.commands` in pyproject.toml (name: the subcommand, value: the package's `cli.register`), and `hil` loads
only the one registrar the command line names, as python-can loads only the interface it is asked for. So
`hil echo` imports no OpenCV, matplotlib or cantools, and a package whose extra is missing never breaks `hil`.
The packages' `cli` modules import their heavy dependencies inside the command functions, so listing every
command (`hil --help`) stays cheap too.

Three kinds of command, three sets of options, given here so that every command of a kind takes them the same way:
a node (`--name`, `--fast`, the bus options), a bus tool or a testbed launcher (the bus options), an offline tool
(none: it reads and writes files).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from importlib.metadata import EntryPoint, entry_points
from typing import Any

from bridge.deployment import add_arguments

COMMANDS_GROUP = "tsat_hil.commands"
TESTBED_GROUP = "tsat_hil.testbed"  # hooks the launcher calls into upper layers (procedure_setup)
FAST_HELP = "fast mode: follow the published sim clock (lockstep rehearsal)"

Registrar = Callable[[argparse._SubParsersAction], None]


class PluginError(RuntimeError):
    """A command or hook that the install does not provide; the message says what to do."""


def _group(name: str) -> dict[str, EntryPoint]:
    return {ep.name: ep for ep in entry_points(group=name)}


def registrars(command: str | None) -> list[Registrar]:
    """The registrar of `command`, or every registrar if `command` is None or unknown (for help and the error
    listing the choices). One registrar may add several commands; each is loaded once. A package whose optional
    dependency is missing is left out of a listing, and named when its own command is asked for."""
    eps = _group(COMMANDS_GROUP)
    if not eps:
        raise PluginError(f"no subcommands are registered under {COMMANDS_GROUP!r}: the install's metadata is older "
                          "than pyproject.toml; run `pip install -e .` in the testbed's folder")
    wanted = [eps[command]] if command in eps else list(eps.values())
    out: dict[str, Registrar] = {}
    for ep in wanted:
        if ep.value in out:
            continue
        try:
            out[ep.value] = ep.load()
        except ModuleNotFoundError as exc:
            if command in eps:
                raise PluginError(f"`hil {command}` needs the Python package {exc.name!r}: pip install it "
                                  f"(or `pip install -e .` in the testbed's folder)") from None
            if exc.name and ep.module.startswith(exc.name):
                continue
            raise
    return list(out.values())


def testbed_hook(name: str) -> Callable[..., Any]:
    """A hook of the testbed launcher provided by an upper layer (e.g. `procedure_setup` from sessions)."""
    eps = _group(TESTBED_GROUP)
    if name not in eps:
        raise PluginError(f"no {name!r} in {TESTBED_GROUP!r}: install the package that provides it "
                          "(`pip install -e .` in the testbed's folder)")
    return eps[name].load()


def node_options(parser: argparse.ArgumentParser, name: str, fast_help: str = FAST_HELP) -> argparse.ArgumentParser:
    """A node command: its name on the bus, fast mode, and the bus options."""
    parser.add_argument("--name", default=name, help=f"node name on the bus (default {name})")
    parser.add_argument("--fast", action="store_true", help=fast_help)
    add_arguments(parser)
    return parser


def camera_option(p: argparse.ArgumentParser) -> None:
    """`--no-camera` (args.camera False) of the embedded testbed's commands, `hil demo` and `hil run`."""
    p.add_argument("--no-camera", dest="camera", action="store_false",
                   help="no synthetic camera and no vision encoder (the truth is the simulation's)")


def bus_options(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """A command that joins the bus without being a testbed node (echo, list, router) or that starts a testbed."""
    add_arguments(parser)
    return parser


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None


def finite_float(text: str) -> float:
    """argparse's float, without NaN and the infinities (no option of any command means them): `hil` gives it to
    every float option (bridge/cli.py)."""
    value = _number(text)
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def within(lo: float, hi: float, unit: str = "") -> Callable[[str], float]:
    """An argparse type: a number in (lo, hi], said with its `unit` when refused (NaN is refused too)."""
    def parse(text: str) -> float:
        value = _number(text)
        if not lo < value <= hi:
            raise argparse.ArgumentTypeError(f"{text} is outside ({lo:g}, {hi:g}]{' ' + unit if unit else ''}")
        return value
    return parse
