"""Bad input, said the one way every `hil` command says it: one line naming the input and the fix, exit status 2.

`InputError` is raised where the input is understood (an option, a file, a config key). Everything else a command
can meet is mapped here, once, by `explain`: a file that cannot be opened (naming the option that gave it), a Zenoh
endpoint or config Zenoh rejects, a value error from a config loader. No traceback reaches a user: an unexpected
error is one line too, exit 1, with its traceback logged only under `-v`.
"""

from __future__ import annotations

import argparse
import errno
import re
from pathlib import Path
from typing import Any

BAD_INPUT = 2
INTERNAL = 1


class InputError(ValueError):
    """Input that cannot be used: `what` names it (an option, a file, a key), `fix` says what to give instead."""

    def __init__(self, what: str, problem: str, fix: str = "") -> None:
        super().__init__(f"{what}: {problem}" + (f"; {fix}" if fix else ""))
        self.what, self.problem, self.fix = what, problem, fix


_FIX_BY_ERRNO = {
    errno.ENOENT: "check the path",
    errno.EISDIR: "give a file, not a folder",
    errno.ENOTDIR: "a part of the path is not a folder",
    errno.EACCES: "choose a place you may read or write",
    errno.EPERM: "choose a place you may read or write",
    errno.EROFS: "the file system is read-only: choose another place",
    errno.ENOSPC: "the disk is full: free space or choose another disk",
    errno.EEXIST: "choose a new name (nothing is ever overwritten)",
}


def zenoh_text(exc: BaseException) -> str:
    """Zenoh's message without its Rust source locations and wrapper noise."""
    text = str(exc)
    inner = re.search(r'msg: "((?:[^"\\]|\\.)*)"', text)
    if inner:
        text = inner.group(1)
    text = re.sub(r"\s+at /\S+?:\d+(:\d+)?\.?", "", text)
    return " ".join(text.split())[:300]


def _option_for(args: argparse.Namespace | None, filename: Any, positionals: frozenset[str] = frozenset()) -> str:
    """The option (or argument) of `args` that gave `filename` or a path inside it, e.g. `--out x.mcap` or
    `--out a/b.mcap: a` (a positional argument by its value alone), else the file itself."""
    if filename is None:
        return "a file"
    target = Path(str(filename))
    if args is not None:
        for name, value in vars(args).items():
            for v in value if isinstance(value, (list, tuple)) else [value]:
                if not isinstance(v, (str, Path)) or name.startswith("_"):
                    continue
                given = Path(str(v))
                if given == target or target in given.parents:
                    option = str(given) if name in positionals else f"--{name.replace('_', '-')} {given}"
                    return option if given == target else f"{option}: {target}"
    return str(target)


def positional_names(parser: argparse.ArgumentParser) -> frozenset[str]:
    """The dests of every positional argument of `parser` and its subcommands (named by value, not as options)."""
    out: set[str] = set()
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                out |= positional_names(child)
        elif not action.option_strings:
            out.add(action.dest)
    return frozenset(out)


def explain(exc: BaseException, args: argparse.Namespace | None = None,
            positionals: frozenset[str] = frozenset()) -> tuple[str, int]:
    """(one line, exit status) for an error that ended a command."""
    if isinstance(exc, InputError):
        return str(exc), BAD_INPUT
    if isinstance(exc, OSError) and exc.errno is not None:
        fix = _FIX_BY_ERRNO.get(exc.errno, "check the path")
        where = _option_for(args, exc.filename, positionals)
        return f"{where}: {exc.strerror or exc}; {fix}", BAD_INPUT
    if type(exc).__module__.startswith("zenoh"):
        return (f"Zenoh refused the bus options: {zenoh_text(exc)}; check --connect, --listen, --rendezvous and "
                f"--zenoh-config"), BAD_INPUT
    if isinstance(exc, (ValueError, UnicodeError)) or type(exc).__module__.split(".")[0] in ("msgspec", "mcap"):
        return f"{' '.join(str(exc).split())[:500] or type(exc).__name__}", BAD_INPUT
    text = " ".join(str(exc).split())[:300]
    return f"internal error {type(exc).__name__}: {text} (run with -v for details)", INTERNAL
