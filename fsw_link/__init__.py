"""The EM link: one DBC dictionary, CAN and serial transports, counted and resynchronising.

Far side (virtual EM) in four lines:
    bus = fsw_link.open_transport("serial:/dev/pts/5")       # or "can:virtual:tsat", "can:socketcan:vcan0"
    link = fsw_link.Link(bus)                                # the default dictionary fsw_link/tsat.dbc
    link.send("TLM_STATUS", {"fsw_time": 1.5, ...})          # frames, seq and framing done here
    record = link.recv(timeout=0.1)                          # complete records only (commands, injections)

On the bus side, `LinkNode(node, transport).run(stop)` is the link node over an already-open transport
(`hil link` is that with the transport opened from --can/--serial).
"""

from bridge.lazy import exports

__getattr__, __all__ = exports(__name__, {
    "fsw_link.bridge_map": ("BridgeMap", "MapError"),
    "fsw_link.clock_sync": ("ClockSync",),
    "fsw_link.dictionary": ("DEFAULT_DBC", "Dictionary", "DictionaryError", "Record", "RecordAssembler"),
    "fsw_link.framing": ("Deframer", "encode_frame"),
    "fsw_link.link": ("Link",),
    "fsw_link.node": ("LinkNode",),
    "fsw_link.stats": ("LinkStats",),
    "fsw_link.transport": ("SerialBus", "TransportError", "open_pty", "open_transport"),
})
