"""CiA 301 COB-IDs (function code + node id) and the counting of frames no handler took."""

from __future__ import annotations

from bridge.wire import WireCounters

NMT_ID = 0x000
SYNC_ID = 0x080
EMCY_BASE = 0x080
TPDO_BASE = {1: 0x180, 2: 0x280, 3: 0x380, 4: 0x480}
RPDO_BASE = {1: 0x200, 2: 0x300, 3: 0x400, 4: 0x500}
SDO_TX_BASE = 0x580  # server -> client
SDO_RX_BASE = 0x600  # client -> server
HEARTBEAT_BASE = 0x700

# function codes (COB-ID bits 7-10) a node id can follow, by service
_NODE_SERVICES = {SYNC_ID: "emcy", SDO_TX_BASE: "sdo_tx", SDO_RX_BASE: "sdo_rx", HEARTBEAT_BASE: "heartbeat",
                  **{base: f"tpdo{n}" for n, base in TPDO_BASE.items()},
                  **{base: f"rpdo{n}" for n, base in RPDO_BASE.items()}}


def count_unhandled(counters: WireCounters, cob_id: int, known_nodes, own_ids=frozenset()) -> None:
    """Count a standard-id frame no handler of this side took."""
    if cob_id in own_ids:
        counters.own_echo += 1
        return
    function, node = cob_id & 0x780, cob_id & 0x7F
    if cob_id in (NMT_ID, SYNC_ID) or function not in _NODE_SERVICES or node == 0:
        counters.unknown_id += 1
    elif node not in known_nodes:
        counters.unexpected_node += 1
    else:
        counters.unknown_id += 1  # a service of a known node this side has no use for
