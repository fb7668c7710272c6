"""Every `hil` subcommand (enumerated from the parser, so a new one is covered without anyone remembering) given
bad arguments and bad input files: no traceback ever, a non-zero exit, and for bad input exit 2 with one line that
names the input. Run in-process through bridge.cli.main (fast), a few end to end as a user runs them."""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from bridge import cli
from conftest import ROOT

# Arguments whose value is a file or folder to read, and those that name something to write.
READS = {"config", "zenoh_config", "calibration", "fswparam", "commands", "rig_config", "camera_config", "dbc", "map",
         "session", "sessions", "file", "token_file"}
WRITES = {"out", "csv", "report", "recordings"}
HANG_S = 60  # a bad input is refused long before this (a loaded machine imports slowly); still running: accepted
HUNG = -1
PROGRESS = open(os.environ["HIL_FUZZ_PROGRESS"], "a") if os.environ.get("HIL_FUZZ_PROGRESS") else None


class Hung(BaseException):
    """Raised by the alarm in a command that went on running with bad input (BaseException: main must not map it)."""


def leaves(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield path, parser
        return
    for name, child in subs[0].choices.items():
        yield from leaves(child, path + (name,))


PARSER = cli.build_parser([])  # every registered subcommand
LEAVES = dict(leaves(PARSER))


GARBAGE = os.urandom(100)


def refresh(d: Path) -> None:
    """The bad files as they were: a command must never change its input, but one that does must not hide the next
    case's result."""
    (d / "folder").mkdir(exist_ok=True)
    (d / "garbage.bin").write_bytes(GARBAGE)
    (d / "bad.toml").write_text("[oops\nx = = 1\n")


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("fuzz")
    refresh(d)
    return {"missing": d / "missing" / "nothing.here", "folder": d / "folder", "garbage": d / "garbage.bin",
            "bad_toml": d / "bad.toml", "unwritable": Path("/proc/hil-fuzz/out.mcap"), "dir": d}


def filler(action: argparse.Action, files: dict[str, Path]) -> list[str]:
    """A value that gets `action` past the parser (the case under test is another argument)."""
    if action.choices:
        return [FILLERS[action.dest] if FILLERS.get(action.dest) in action.choices else str(next(iter(action.choices)))]
    if action.dest in READS:
        return [str(files["garbage"])]
    if action.dest in WRITES:
        return [str(files["dir"] / f"new-{action.dest}.out")]
    return {"key": ["truth/**"], "source": [str(files["missing"])], "name": ["ad-static"]}.get(action.dest, ["x"])


EXECS = {("node",)}  # `hil node NAME` execs the node's command
FILLERS = {"name": "record"}  # `hil node record`: the one node that reads --out
BUS_OPTIONS = ("rig", "mode", "connect", "listen", "rendezvous", "zenoh_config")


def cases(files: dict[str, Path]):
    """(subcommand path, argv) pairs, each with exactly one bad argument."""
    for bad in ("missing", "folder", "garbage", "bad_toml"):
        yield ("echo",), ["echo", "truth", "--timeout", "5", "--zenoh-config", str(files[bad])]
    for bad in ("garbage", "tcp/", "tcp/127.0.0.1:99999", "udp/[::1"):
        yield ("echo",), ["echo", "truth", "--timeout", "5", "--connect", bad]
        yield ("echo",), ["echo", "truth", "--timeout", "5", "--listen", bad]
    for bad in ("a/b", "*", "", "x#y"):
        yield ("echo",), ["echo", "truth", "--timeout", "5", "--rig", bad]
    for path, parser in LEAVES.items():
        yield path, [*path, "--no-such-option"]
        required = [a for a in parser._actions if a.required and a.dest != "help"]
        for action in parser._actions:
            if action.dest == "help" or action.nargs == 0 or action.dest in BUS_OPTIONS:
                continue  # the bus options are the same everywhere: fuzzed once, on `hil echo`, below
            if action.type is cli.finite_float:
                bad = ["nan", "inf", "ten"]
            elif action.type is int:
                bad = ["1.5"]
            elif action.choices:
                bad = ["no-such-choice"]
            elif action.dest in READS:
                bad = [str(files[k]) for k in ("missing", "folder", "garbage", "bad_toml")]
            elif action.dest in WRITES:
                bad = [str(files["unwritable"]), str(files["garbage"] / "x")]
            else:
                continue
            for value in bad:
                argv = list(path)
                for other in required:
                    if other is not action:
                        argv += ([other.option_strings[0]] if other.option_strings else []) + filler(other, files)
                argv += ([action.option_strings[0]] if action.option_strings else []) + [value]
                yield path, argv


_running: list[str] | None = None  # the argv a timer may interrupt (a late SIGUSR1 after it is done is ignored)


def _interrupt(*_a) -> None:
    if _running is not None:
        raise Hung(f"hil {' '.join(_running)} still running after {HANG_S} s: it accepted bad input")


def run_main(argv: list[str]) -> int:
    """`hil ARGV` in this process; a command still running after HANG_S is interrupted (SIGUSR1 from a timer, so
    pytest-timeout keeps SIGALRM) and reported as HUNG."""
    global _running
    saved = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    signal.signal(signal.SIGUSR1, _interrupt)
    timer = threading.Timer(HANG_S, signal.pthread_kill, (threading.main_thread().ident, signal.SIGUSR1))
    _running = argv
    timer.start()
    try:
        return cli.main(argv)
    except SystemExit as exc:  # argparse
        return int(exc.code or 0)
    except Hung as exc:
        print(exc, file=sys.stderr)
        return HUNG
    finally:
        _running = None
        timer.cancel()
        for sig, handler in saved.items():
            signal.signal(sig, handler)


@pytest.mark.timeout(600, method="thread")  # SIGALRM stays out of it (see run_main)
def test_every_subcommand_refuses_bad_arguments_and_files_without_a_traceback(files, endpoint, capsys, caplog):
    seen, failures = set(), []
    for path, argv in cases(files):
        seen.add(path)
        bus = ["--rendezvous", endpoint] if any("--rendezvous" in a.option_strings
                                               for a in LEAVES[path]._actions) else []
        refresh(files["dir"])
        if PROGRESS:
            print("hil", *argv, file=PROGRESS, flush=True)
        if path in EXECS:  # it replaces its process with the node's own command: run it as a user would
            done = subprocess.run([sys.executable, "-m", "bridge.cli", *argv, *bus], capture_output=True, text=True,
                                  timeout=60, cwd=ROOT)
            print(done.stdout, end="")
            print(done.stderr, end="", file=sys.stderr)
            status = done.returncode
        else:
            status = run_main(argv + bus)
        out, err = capsys.readouterr()
        logged = caplog.text
        caplog.clear()
        if "Traceback" in out + err + logged or status in (0, HUNG):
            failures.append(f"hil {' '.join(argv)}: exit {status}\n{err[-600:]}{logged[-600:]}")
        elif status == 2 and "usage:" not in err and not any(
                line.startswith(("hil ", "hil:")) for line in err.splitlines()):
            failures.append(f"hil {' '.join(argv)}: exit 2 without a `hil {path[0]}: ...` line: {err[-300:]!r}")
    assert seen == set(LEAVES)
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize("argv, names", [
    (["echo", "truth", "--rig", "a/b"], "--rig a/b"),
    (["echo", "tsat/**/#"], "key expression"),
    (["echo", "truth", "--connect", "garbage"], "--connect garbage"),
    (["record", "--out", "/proc/hil-fuzz/x.mcap"], "/proc/hil-fuzz/x.mcap"),
])
def test_as_a_user_runs_it_one_line_exit_2(argv, names, endpoint):
    done = subprocess.run([sys.executable, "-m", "bridge.cli", *argv, "--rendezvous", endpoint, "--timeout", "1"]
                          if argv[0] == "echo" else [sys.executable, "-m", "bridge.cli", *argv, "--rendezvous",
                                                     endpoint], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    errors = [line for line in done.stderr.splitlines() if line.startswith("hil ") and names in line]
    assert len(errors) == 1, done.stderr
