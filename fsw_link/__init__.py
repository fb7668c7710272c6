"""The EM link: one DBC dictionary, CAN and serial transports, counted and resynchronising.

Far side (virtual EM) in four lines:
    bus = fsw_link.open_transport("serial:/dev/pts/5")       # or "can:virtual:tsat", "can:socketcan:vcan0"
    link = fsw_link.Link(bus)                                # the default dictionary fsw_link/tsat.dbc
    link.send("TLM_STATUS", {"fsw_time": 1.5, ...})          # frames, seq and framing done here
    record = link.recv(timeout=0.1)                          # complete records only (commands, injections)

On the bus side, `LinkNode(node, transport).run(stop)` is the link node over an already-open transport
(`hil link` is that with the transport opened from --can/--serial).
"""

from fsw_link.bridge_map import BridgeMap, MapError
from fsw_link.clock_sync import ClockSync
from fsw_link.dictionary import DEFAULT_DBC, Dictionary, DictionaryError, Record, RecordAssembler
from fsw_link.framing import Deframer, encode_frame
from fsw_link.link import Link
from fsw_link.node import LinkNode
from fsw_link.stats import LinkStats
from fsw_link.transport import SerialBus, TransportError, open_pty, open_transport

__all__ = [
    "DEFAULT_DBC", "BridgeMap", "ClockSync", "Deframer", "Dictionary", "DictionaryError", "Link", "LinkNode",
    "LinkStats", "MapError", "Record", "RecordAssembler", "SerialBus", "TransportError", "encode_frame", "open_pty",
    "open_transport",
]
