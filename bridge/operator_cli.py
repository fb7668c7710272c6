"""`hil chamber override`, `hil ppu hv`, `hil fault`: an operator's one-shot commands from a terminal, onto a running
testbed's bus. A hazardous one (bridge/hazards.toml) needs `--yes`: without it nothing is sent and the command
ends with one line naming it (exit 2). Each is sent with `--operator` (default: the login name) and a hazardous one
is logged as a `hazardous_command` SessionEvent, which the recorder keeps. `send_once` is also `hil ground`'s
(fsw_link/cli.py)."""

from __future__ import annotations

import argparse
import getpass
import sys
import threading
from typing import Callable

from bridge.commands import node_options, within
from bridge.interlock import InterlockConfig

WAIT_S = 10.0  # for the bus's subscribers (and, in fast mode, its clock) before sending


def operator_options(p: argparse.ArgumentParser, name: str) -> argparse.ArgumentParser:
    """What every one-shot operator command takes: who sends it, the confirmation, and the node options."""
    p.add_argument("--operator", default=None, help="who sends it, logged with it (default: your login name)")
    p.add_argument("--yes", action="store_true", help="confirm a hazardous command (else it is refused, exit 2)")
    return node_options(p, name, fast_help="fast mode: stamp the command with the published sim clock")


def send_once(args: argparse.Namespace, key_of: Callable, build: Callable, hazards, prog: str) -> int:
    """Build the message (`build(t, operator)`), ask for --yes if it is hazardous, then send it once the bus has a
    subscriber for its key (`key_of(keys)`), and log it; 0 when sent."""
    from bridge import messages as m
    from bridge.clock import make_clock
    from bridge.deployment import Deployment
    from bridge.hazards import confirm, describe, log_sent
    from bridge.node import Node
    from bridge.peers import wait_for_subscribers

    operator = args.operator or getpass.getuser()
    hazard = hazards.hazard(build(0.0, operator))
    confirm(hazard, build(0.0, operator), args.yes)  # nothing joins the bus before the operator has said yes
    dep = Deployment.from_args(args)
    dep.may_host = False  # a command never becomes a testbed's meeting point
    with Node(args.name, dep, rig=args.rig) as node:
        clock = make_clock(node, args.fast, participant=False, ledger=False)
        try:
            key = key_of(node.keys)
            if args.fast and not _clock_up(clock):
                print(f"{prog}: no fast-mode clock on the bus within {WAIT_S:g} s: not sent (is the testbed up "
                      "with --fast?)", file=sys.stderr)
                return 1
            if not wait_for_subscribers(node, [key, node.keys.session("event")], WAIT_S):
                print(f"{prog}: nobody on rig {args.rig} subscribes to {node.keys.relative(key)}: not sent (is the "
                      "testbed up, on these bus options?)", file=sys.stderr)
                return 1
            msg = build(node.now(), operator)
            node.publish(key, msg)
            node.event("info", "operator_command", f"{operator}: {describe(msg)}", operator=operator,
                       key=node.keys.relative(key), message=m.to_builtins(msg))
            if hazard is not None:
                log_sent(node, hazard, msg, operator, key)
            print(f"{prog}: sent {describe(msg)} as {operator}" + (f" ({hazard.name}, logged)" if hazard else ""))
        finally:
            clock.stop()
    return 0


def _clock_up(clock) -> bool:
    """Whether the fast-mode clock has been heard within WAIT_S (an onlooker waits for the master's first tick)."""
    waiter = threading.Thread(target=clock.wait_until, args=(0.0,), daemon=True)
    waiter.start()
    waiter.join(WAIT_S)
    return not waiter.is_alive()


def _hazards(args: argparse.Namespace):
    from bridge.em_model import EMConfig
    from bridge.hazards import Hazards

    return Hazards.load(em=EMConfig.load(getattr(args, "rig_config", None)))


def cmd_override(args: argparse.Namespace) -> int:
    from bridge import messages as m

    if args.clear:
        action, extra = "interlock_override_clear", {}
    elif not args.reason or not args.reason.strip():
        print("hil chamber override: --reason is required: say why the interlock is overridden (it is logged)",
              file=sys.stderr)
        return 2
    else:
        action, extra = "interlock_override", {"reason": args.reason.strip(), "duration_s": args.duration_s}
    return send_once(args, lambda k: k.session("operator"), lambda t, who: m.OperatorCommand(
        t=t, source="sim", action=action, args=extra, operator=who), _hazards(args), "hil chamber override")


def cmd_hv(args: argparse.Namespace) -> int:
    from bridge import messages as m

    on = args.state == "on"
    return send_once(args, lambda k: k.ppu_cmd, lambda t, who: m.PpuCommand(t=t, source="sim", hv_on=on, operator=who),
                     _hazards(args), f"hil ppu hv {args.state}")


def cmd_fault(args: argparse.Namespace) -> int:
    from bridge import messages as m

    if args.duration_s < 0.0:
        print(f"hil fault: --duration-s {args.duration_s:g}: give S >= 0 (0: until cleared)", file=sys.stderr)
        return 2

    def build(t: float, who: str) -> m.FaultInjection:
        return m.FaultInjection(t=t, source="sim", target=args.target, kind=args.kind, value=args.value, t_start=t,
                                t_end=t + args.duration_s if args.duration_s > 0 else None, operator=who)

    return send_once(args, lambda k: k.fault, build, _hazards(args), "hil fault")


def add_override(chamber: argparse._SubParsersAction) -> None:
    """`hil chamber override`: joined to the chamber command that rig/gauge/cli.py registers."""
    o = chamber.add_parser("override", help="override the thrust interlock for a while (hazardous: needs --yes; logged)")
    o.add_argument("--reason", help="why (logged with the override)")
    o.add_argument("--duration-s", type=within(0.0, InterlockConfig.override_max_s, "s"), default=60.0,
                   help=f"how long it holds, s (default 60, at most {InterlockConfig.override_max_s:g}: "
                        "an override ends)")
    o.add_argument("--clear", action="store_true", help="end an override in force instead")
    operator_options(o, "operator")
    o.set_defaults(func=cmd_override)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("ppu", help="the PPU's operator actions (high voltage)")
    pp = p.add_subparsers(dest="ppu_command", required=True, metavar="ACTION")
    h = pp.add_parser("hv", help="the high voltage on (hazardous: needs --yes) or off, every channel")
    h.add_argument("state", choices=("on", "off"))
    operator_options(h, "operator")
    h.set_defaults(func=cmd_hv)

    p = sub.add_parser("fault", help="inject a fault (on a channel with hardware: hazardous, needs --yes)")
    p.add_argument("target", help="sun/<face>, gyro/<face>, mag, thruster/<i>, camera, chamber or gauge")
    p.add_argument("kind", help="dead, stuck, bias, noise, delay (sensors; the gauge all but delay), failed, weak, "
                                "arc (thrusters), blackout (camera), leak, vent (chamber), clear")
    p.add_argument("--value", type=float, default=0.0,
                   help="bias, sigma, delay s, efficiency, arc A, leak Pa m^3/s or vent m^3/s (default 0)")
    p.add_argument("--duration-s", type=float, default=0.0, help="testbed seconds from now (default 0: until cleared)")
    p.add_argument("--rig-config", help="rig config whose [em] table is the EM model (which channels have hardware)")
    operator_options(p, "operator")
    p.set_defaults(func=cmd_fault)
