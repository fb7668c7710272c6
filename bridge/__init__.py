"""The bridge: message types, key expressions, Zenoh deployments, nodes with health, the testbed clock.

Everything else in the testbed meets through these names only.
"""

from bridge import messages
from bridge.clock import Clock, SimClock, SimClockMaster, WallClock, make_clock
from bridge.deployment import Deployment, add_arguments, free_loopback_port
from bridge.keys import Keys, message_type_for
from bridge.node import Node

__all__ = [
    "messages", "Clock", "SimClock", "SimClockMaster", "WallClock", "make_clock",
    "Deployment", "add_arguments", "free_loopback_port", "Keys", "message_type_for", "Node",
]
