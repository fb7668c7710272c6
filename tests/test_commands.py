"""`hil` as the base sees it: subcommands found through entry points and loaded only when named (a bus tool
imports no OpenCV, matplotlib, cantools, viser or scipy), every node command with the same node and bus options,
every offline tool with none; and the base's one throttled event."""

from __future__ import annotations

import argparse
import subprocess
import sys

from bridge import messages as m
from bridge.cli import build_parser
from bridge.throttle import EventThrottle
from conftest import ROOT, wait_for

NODE_OPTIONS = {"--name", "--fast", "--rig", "--rendezvous", "--connect", "--listen", "--mode", "--zenoh-config"}
BUS_OPTIONS = NODE_OPTIONS - {"--name", "--fast"}
NODES = ("rig run", "em", "link", "vision run", "route", "record", "session-manager", "dashboard", "replay")
OFFLINE = ("rig render-clip", "vision track", "vision calibrate", "analyze", "sessions recover", "procedures")
HEAVY = ("cv2", "matplotlib", "cantools", "viser", "scipy")


def leaf_parsers(parser: argparse.ArgumentParser, prefix: str = "") -> dict[str, argparse.ArgumentParser]:
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        return {prefix: parser}
    out: dict[str, argparse.ArgumentParser] = {}
    for name, child in subs[0].choices.items():
        out.update(leaf_parsers(child, f"{prefix} {name}".strip()))
    return out


def options(parser: argparse.ArgumentParser) -> set[str]:
    return {o for a in parser._actions for o in a.option_strings}


def test_node_commands_share_their_options_and_offline_tools_take_none() -> None:
    leaves = leaf_parsers(build_parser(["--help"]))
    for cmd in NODES:
        assert NODE_OPTIONS <= options(leaves[cmd]), f"hil {cmd}: missing {NODE_OPTIONS - options(leaves[cmd])}"
    for cmd in OFFLINE:
        assert not NODE_OPTIONS & options(leaves[cmd]), f"hil {cmd} takes {NODE_OPTIONS & options(leaves[cmd])}"
    for cmd in ("echo", "list", "router", "demo", "up", "run"):
        assert BUS_OPTIONS <= options(leaves[cmd]), cmd


def imported_by(*argv: str) -> set[str]:
    """The top-level modules and packages a `hil ARGV` process has imported once its parser has run."""
    code = ("import sys\nfrom bridge.cli import main\ntry:\n    main(sys.argv[1:])\nexcept SystemExit:\n    pass\n"
            "print(' '.join(sorted(sys.modules)), file=sys.stderr)")
    out = subprocess.run([sys.executable, "-c", code, *argv], cwd=ROOT, capture_output=True, text=True, timeout=60)
    return set(out.stderr.split())


def test_a_bus_tool_loads_no_other_package() -> None:
    echo = imported_by("echo", "--help")
    assert not echo & {"rig", "vision", "fsw_link", "sessions", "dashboard", *HEAVY}
    analyze = imported_by("analyze", "--help")  # its own package's CLI only: the analysis runs with the command
    assert "sessions.cli" in analyze and not analyze & {"rig", "vision", "dashboard", "sessions.analysis", *HEAVY}
    assert not imported_by("--help") & set(HEAVY)  # listing every command stays cheap


def test_throttled_events_say_how_many_were_held_back(make_node) -> None:
    node, watcher = make_node("noisy"), make_node("watcher")
    events: list[m.SessionEvent] = []
    watcher.subscribe(watcher.keys.session("event"), lambda e, _k: events.append(e), m.SessionEvent)
    throttle = EventThrottle(node, every_s=0.3)
    wait_for(lambda: (throttle.event("warning", "probe", "linked?"), events)[1], timeout=10)
    throttle.every_s = 3600.0
    sent = [throttle.event("warning", "bad_input", f"bad {i}") for i in range(5)]
    assert sent == [True, False, False, False, False]
    assert throttle.event("warning", "bad_input", "other key", per="bad_input/2")  # its own bucket
    throttle.every_s = 0.0
    assert throttle.event("warning", "bad_input", "bad again")
    wait_for(lambda: len([e for e in events if e.kind == "bad_input"]) == 3, timeout=10)
    bad = [e for e in events if e.kind == "bad_input"]
    assert [(e.text, e.data["suppressed_since_last"]) for e in bad] == [("bad 0", 0), ("other key", 0),
                                                                        ("bad again", 4)]
