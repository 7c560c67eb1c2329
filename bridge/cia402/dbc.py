"""A DBC of a setup's CiA 402 frames, made with cantools from the PDO maps the master configures.

The PDO messages are read from canopen's PdoMaps as bridge.cia402.pdo.map_pdos sets them (COB-ID,
mapped objects at their bit offsets and lengths, signedness from the OD data type), so the DBC
follows the layout rather than repeating it. DBC frames have fixed ids, so the database belongs to
one drive configuration (its node ids); scale factors carry each joint's units (rad, rad/s, N m
at the joint, direction included), so cantools, can-utils and CAN GUIs show joint values. The
project ships the one of its virtual two-link setup; regenerate it after changing either:

    python -m bridge.dbc bridge/drives/virtual_two_link.toml bridge/cia402/data/virtual_two_link_cst.dbc
"""

from __future__ import annotations

from pathlib import Path

import canopen
from cantools.database.can import Database, Message, Node, Signal
from cantools.database.conversion import BaseConversion
from canopen.objectdictionary.datatypes import SIGNED_TYPES

from bridge.cia402 import cob_ids
from bridge.cia402 import profile as cia402
from bridge.cia402.config import Cia402Config, JointDrive
from bridge.cia402.pdo import map_pdos

SHIPPED_DBC = Path(__file__).parent / "data" / "virtual_two_link_cst.dbc"
NMT_STATE_CHOICES = {0: "boot_up", 4: "stopped", 5: "operational", 127: "pre_operational"}


def _signal(name, start, length, signed, scale=1.0, unit=None, comment=None, choices=None):
    return Signal(name, start, length, byte_order="little_endian", is_signed=signed,
                  conversion=BaseConversion.factory(scale=scale, offset=0, choices=choices, is_float=False),
                  unit=unit, comment=comment)


def _object_signals(drive: JointDrive) -> dict[int, tuple]:
    """Per mappable object: (signal name, scale to joint units, unit, comment)."""
    nm_per_permille = drive.rated_joint_torque_nm / 1000.0 * drive.direction
    return {
        cia402.POSITION_ACTUAL: ("position_actual", drive.direction / drive.counts_per_rad, "rad",
                                 "0x6064 position actual value (counts), as joint angle"),
        cia402.VELOCITY_ACTUAL: ("velocity_actual", drive.direction / drive.velocity_units_per_rad_s, "rad/s",
                                 "0x606C velocity actual value, as joint velocity"),
        cia402.STATUSWORD: ("statusword", 1.0, None, "0x6041 statusword"),
        cia402.TORQUE_ACTUAL: ("torque_actual", nm_per_permille, "N m",
                               "0x6077 torque actual value (per mille of rated torque), as joint torque"),
        cia402.CONTROLWORD: ("controlword", 1.0, None, "0x6040 controlword"),
        cia402.TARGET_TORQUE: ("target_torque", nm_per_permille, "N m",
                               "0x6071 target torque (per mille of rated torque), as joint torque"),
    }


def _pdo_message(pdo_map, drive: JointDrive, kind: str, number: int) -> Message:
    known = _object_signals(drive)
    signals = []
    for var in pdo_map.map:
        name, scale, unit, comment = known.get(var.index, (var.name.lower().replace(" ", "_"), 1.0, None, None))
        signals.append(_signal(f"{drive.name}_{name}", var.offset, var.length, var.od.data_type in SIGNED_TYPES,
                               scale, unit, comment))
    length = sum(var.length for var in pdo_map.map) // 8
    sender = drive.name if kind == "TPDO" else "master"
    comment = None
    if kind == "TPDO" and pdo_map.trans_type in cia402.EVENT_TRANSMISSIONS:
        comment = (f"event-driven (transmission type {pdo_map.trans_type}): on change, inhibit time "
                   f"{pdo_map.inhibit_time / 10:g} ms, event timer {pdo_map.event_timer} ms")
    return Message(pdo_map.cob_id, f"{kind}{number}_{drive.name}", length, signals, senders=[sender], comment=comment)


def database_for(config: Cia402Config, actuation: str = "immediate") -> Database:
    messages = [Message(cob_ids.SYNC_ID, "SYNC", 1, [_signal("sync_counter", 0, 8, False)],
                        comment="CANopen SYNC with its counter (0x1019 = 240: 1..240)", senders=["master"])]
    for drive in config.joints:
        n, name = drive.node_id, drive.name
        node = canopen.LocalNode(n, canopen.import_od(str(config.eds_path), n))
        numbers = ([("TPDO", k) for k in cia402.tpdo_layout(config.pdo.on_change)]
                   + [("RPDO", k) for k in cia402.RPDO_LAYOUT])
        messages += [_pdo_message(pdo_map, drive, kind, number)
                     for pdo_map, (kind, number) in zip(map_pdos(node, actuation, config.pdo), numbers)]
        messages += [
            Message(cob_ids.HEARTBEAT_BASE + n, f"HEARTBEAT_{name}", 1, [
                _signal(f"{name}_nmt_state", 0, 8, False, choices=NMT_STATE_CHOICES),
            ], senders=[name]),
            Message(cob_ids.EMCY_BASE + n, f"EMCY_{name}", 8, [
                _signal(f"{name}_error_code", 0, 16, False),
                _signal(f"{name}_error_register", 16, 8, False),
            ], senders=[name]),
        ]
    nodes = [Node("master")] + [Node(drive.name) for drive in config.joints]
    return Database(messages, nodes=nodes)
