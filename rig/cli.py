"""`hil rig ...`: the truth simulator's subcommands."""

from __future__ import annotations

import argparse

from rig.camera_clip import register_render_clip


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("rig", help="the truth simulator of the maglev rig")
    rig_sub = p.add_subparsers(dest="rig_command", required=True, metavar="COMMAND")
    register_render_clip(rig_sub)
