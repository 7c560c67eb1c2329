"""A DBC of a setup's CiA 402 frames, made with cantools from the drive configuration.

DBC frames have fixed ids, so the database belongs to one drive configuration (its node ids);
scale factors carry each joint's units (rad, rad/s, N m at the joint, direction included), so
cantools, can-utils and CAN GUIs show joint values. The project ships the one of its virtual
two-link setup; regenerate it after changing the configuration:

    python -m bridge.dbc bridge/drives/virtual_two_link.toml bridge/cia402/data/virtual_two_link_cst.dbc
"""

from __future__ import annotations

from pathlib import Path

from cantools.database.can import Database, Message, Node, Signal
from cantools.database.conversion import BaseConversion

from bridge.cia402 import cob_ids as cia402
from bridge.cia402.config import Cia402Config as DriveConfig

SHIPPED_DBC = Path(__file__).parent / "data" / "virtual_two_link_cst.dbc"
NMT_STATE_CHOICES = {0: "boot_up", 4: "stopped", 5: "operational", 127: "pre_operational"}


def _signal(name, start, length, signed, scale=1.0, unit=None, comment=None, choices=None):
    return Signal(name, start, length, byte_order="little_endian", is_signed=signed,
                  conversion=BaseConversion.factory(scale=scale, offset=0, choices=choices, is_float=False),
                  unit=unit, comment=comment)


def database_for(config: DriveConfig) -> Database:
    messages = [Message(cia402.SYNC_ID, "SYNC", 0, [], comment="CANopen SYNC, no counter", senders=["master"])]
    for drive in config.joints:
        n, name = drive.node_id, drive.name
        nm_per_permille = drive.rated_joint_torque_nm / 1000.0 * drive.direction
        messages += [
            Message(cia402.TPDO_BASE[1] + n, f"TPDO1_{name}", 8, [
                _signal(f"{name}_position_actual", 0, 32, True, drive.direction / drive.counts_per_rad, "rad",
                        "0x6064 position actual value (counts), as joint angle"),
                _signal(f"{name}_velocity_actual", 32, 32, True, drive.direction / drive.velocity_units_per_rad_s,
                        "rad/s", "0x606C velocity actual value, as joint velocity"),
            ], senders=[name]),
            Message(cia402.TPDO_BASE[2] + n, f"TPDO2_{name}", 4, [
                _signal(f"{name}_statusword", 0, 16, False, comment="0x6041 statusword"),
                _signal(f"{name}_torque_actual", 16, 16, True, nm_per_permille, "N m",
                        "0x6077 torque actual value (per mille of rated torque), as joint torque"),
            ], senders=[name]),
            Message(cia402.RPDO_BASE[1] + n, f"RPDO1_{name}", 4, [
                _signal(f"{name}_controlword", 0, 16, False, comment="0x6040 controlword"),
                _signal(f"{name}_target_torque", 16, 16, True, nm_per_permille, "N m",
                        "0x6071 target torque (per mille of rated torque), as joint torque"),
            ], senders=["master"]),
            Message(cia402.HEARTBEAT_BASE + n, f"HEARTBEAT_{name}", 1, [
                _signal(f"{name}_nmt_state", 0, 8, False, choices=NMT_STATE_CHOICES),
            ], senders=[name]),
            Message(cia402.EMCY_BASE + n, f"EMCY_{name}", 8, [
                _signal(f"{name}_error_code", 0, 16, False),
                _signal(f"{name}_error_register", 16, 8, False),
            ], senders=[name]),
        ]
    nodes = [Node("master")] + [Node(drive.name) for drive in config.joints]
    return Database(messages, nodes=nodes)

