"""The per-frame hot path of the PDOs: a struct layout compiled once from a canopen PdoMap.

canopen configures the PDOs (SDO writes of 0x14xx/0x16xx/0x18xx/0x1Axx via PdoMap.save(), read
back with PdoMap.read()) and owns the layout: which objects, at which bit offsets, of which OD data
type. Only the per-cycle packing is done here, with one struct.Struct per PDO, because canopen's
own per-frame path does not fit the budget (canopen's PdoVariable.raw + transmit() took 2-3x the
time of these layouts per cycle: benchmarks/HISTORY.md, benchmarks/bench_canopen_pdo.py). The
same module maps the PDOs (map_pdos) and sizes a cycle's frames (cycle_frame_lengths)."""

from __future__ import annotations

import struct

from canopen.objectdictionary import ODVariable


class PdoLayoutError(ValueError):
    """A PDO mapping this hot path cannot pack (bit fields, non-struct types, over 8 bytes)."""


class PdoLayout:
    """cob_id, the mapped (index, subindex) pairs in order, and pack/unpack of their raw values."""

    def __init__(self, pdo_map):
        if pdo_map.cob_id is None:
            raise PdoLayoutError(f"{pdo_map.com_record.od.name}: COB-ID not read or configured yet")
        formats = []
        offset = 0
        for var in pdo_map.map:
            if var.offset != offset or var.length % 8:
                raise PdoLayoutError(f"{pdo_map.name}: {var.name} at bit {var.offset}, {var.length} bits: "
                                     "only byte-aligned whole objects are supported")
            code = ODVariable.STRUCT_TYPES.get(var.od.data_type)
            if not isinstance(code, struct.Struct) or code.size * 8 != var.length:
                raise PdoLayoutError(f"{pdo_map.name}: {var.name} has data type 0x{var.od.data_type:X}, "
                                     f"{var.length} bits, which has no struct format")
            formats.append(code.format.lstrip("<"))
            offset += var.length
        self.struct = struct.Struct("<" + "".join(formats))
        if self.struct.size > 8:
            raise PdoLayoutError(f"{pdo_map.name}: {self.struct.size} bytes mapped, a CAN frame holds 8")
        self.cob_id: int = pdo_map.cob_id
        self.objects: tuple[tuple[int, int], ...] = tuple((v.index, v.subindex) for v in pdo_map.map)
        self.length = self.struct.size
        self.name = pdo_map.name
        self.pack = self.struct.pack
        self.unpack = self.struct.unpack

    def position(self, index: int, subindex: int = 0) -> int:
        """Where object (index, subindex) is in the unpacked tuple."""
        try:
            return self.objects.index((index, subindex))
        except ValueError:
            raise PdoLayoutError(f"{self.name} does not map 0x{index:04X}:{subindex:02X}") from None


def map_pdos(node, actuation: str, pdo=None) -> list:
    """The node's PDO maps as this project configures them (profile.tpdo_layout of the drive file's
    [pdo], RPDO_LAYOUT; COB-IDs by CiA 301; TPDOs on every SYNC, or the status TPDO event-driven
    with its inhibit time and event timer; RPDOs by actuation timing), set in canopen's PdoMaps, not
    sent: the master save()s them to the drive over SDO, the DBC reads its frames from them. pdo:
    bridge.cia402.config.PdoMapping (None: the default, everything on SYNC)."""
    from bridge.cia402 import cob_ids, profile

    on_change = pdo is not None and pdo.on_change
    maps = []
    for pdos, layout, base, transmission in (
            (node.tpdo, profile.tpdo_layout(on_change), cob_ids.TPDO_BASE, profile.TPDO_TRANSMISSION_EVERY_SYNC),
            (node.rpdo, profile.RPDO_LAYOUT, cob_ids.RPDO_BASE, profile.RPDO_TRANSMISSION[actuation])):
        for number, objects in layout.items():
            pdo_map = pdos[number]
            pdo_map.clear()
            for index in objects:
                pdo_map.add_variable(index)
            pdo_map.cob_id = base[number] + node.id
            pdo_map.trans_type = transmission
            if on_change and pdos is node.tpdo and number == profile.STATUS_TPDO:
                pdo_map.trans_type = profile.TPDO_TRANSMISSION_EVENT
                pdo_map.inhibit_time = pdo.inhibit_100us  # canopen writes 0x18xx:03 (100 us) and :05 (ms)
                pdo_map.event_timer = pdo.status_event_timer_ms
            pdo_map.enabled = True
            maps.append(pdo_map)
    return maps


def mapped_length(od, objects) -> int:
    """Data bytes of a PDO mapping these objects (indices into the object dictionary od)."""
    return sum(len(od[index]) for index in objects) // 8


def cycle_frame_lengths(config, od=None) -> list:
    """Data lengths of one CST cycle: SYNC (1 byte: its counter), then per joint its TPDOs and RPDOs as the
    master maps them (profile.tpdo_layout, RPDO_LAYOUT), sized from the object dictionary (the
    configured EDS's by default). An event-driven status TPDO (on_change) is a busload.EventFrame:
    counted at its worst-case rate, once per max(inhibit time, period)."""
    import canopen

    from bridge.busload import EventFrame
    from bridge.cia402 import profile

    if od is None:
        od = canopen.import_od(str(config.eds_path), config.joints[0].node_id)
    pdo = config.pdo
    per_joint: list = []
    for number, objects in profile.tpdo_layout(pdo.on_change).items():
        length = mapped_length(od, objects)
        event = pdo.on_change and number == profile.STATUS_TPDO
        per_joint.append(EventFrame(length, pdo.inhibit_100us * 1e-4) if event else length)
    per_joint += [mapped_length(od, objects) for objects in profile.RPDO_LAYOUT.values()]
    return [1] + per_joint * len(config.joints)
