"""The EM link: one DBC dictionary, CAN and serial transports, counted and resynchronising.

Far side (virtual EM) in four lines:
    bus = fsw_link.open_transport("serial:/dev/pts/5")       # or "can:virtual:tsat", "can:socketcan:vcan0"
    link = fsw_link.Link(bus)                                # the default dictionary fsw_link/tsat.dbc
    link.send("TLM_STATUS", {"fsw_time": 1.5, ...})          # frames, seq and framing done here
    record = link.recv(timeout=0.1)                          # complete records only (commands, injections)

On the bus side, `LinkNode(node, transport).run(stop)` is the link node over an already-open transport
(`hil link` is that with the transport opened from --can/--serial).
"""

from bridge.lazy import lazy_exports

__getattr__, __dir__ = lazy_exports(__name__, {
    "fsw_link.bridge_map": ("BridgeMap", "MapError"),
    "fsw_link.can_log": ("CanLog",),
    "fsw_link.clock_sync": ("ClockSync",),
    "fsw_link.dictionary": ("DEFAULT_DBC", "Dictionary", "DictionaryError", "Record", "RecordAssembler"),
    "fsw_link.framing": ("Deframer", "encode_frame"),
    "fsw_link.link": ("Link",),
    "fsw_link.node": ("LinkNode",),
    "fsw_link.stats": ("LinkStats",),
    "fsw_link.transport": ("ReplayBus", "SerialBus", "TransportError", "open_pty", "open_transport"),
})

__all__ = [
    "DEFAULT_DBC", "BridgeMap", "CanLog", "ClockSync", "Deframer", "Dictionary", "DictionaryError", "Link",
    "LinkNode", "LinkStats", "MapError", "Record", "RecordAssembler", "ReplayBus", "SerialBus", "TransportError",
    "encode_frame", "open_pty", "open_transport",
]
