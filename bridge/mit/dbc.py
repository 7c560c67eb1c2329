"""A DBC of a setup's MIT-mode frames, made with cantools: per joint its command (on its CAN id) and
one reply message on the master's id, multiplexed by its first byte (the drive's id). Scale and
offset are each field's uint_to_float (span / (2^bits - 1), from -MAX), signed by the joint's
direction, so the tools show joint values; the special frames (FF x7 then FC/FD/FE) arrive on the
command ids and decode as commands at the fields' ends. The project ships the one of its virtual
two-link setup (a test keeps it current); regenerate it after changing either:

    python -m bridge.dbc bridge/drives/mit_two_link.toml bridge/mit/data/mit_two_link.dbc
"""

from __future__ import annotations

from pathlib import Path

from cantools.database.can import Database, Message, Node, Signal
from cantools.database.conversion import BaseConversion

from bridge.mit.codec import COMMAND_LENGTH, KD_BITS, KP_BITS, P_BITS, REPLY_LENGTH, T_BITS, V_BITS
from bridge.mit.config import MitConfig, MitJoint

SHIPPED_DBC = Path(__file__).parent / "data" / "mit_two_link.dbc"


def _field(name: str, start: int, bits: int, low: float, high: float, unit: str | None, direction: int = 1,
           **multiplex) -> Signal:
    """A big-endian field; start: its most significant bit in DBC numbering (byte * 8 + bit, bit 7 first)."""
    scale = (high - low) / ((1 << bits) - 1)
    return Signal(name, start, bits, byte_order="big_endian", is_signed=False,
                  conversion=BaseConversion.factory(scale=direction * scale, offset=direction * low, is_float=False),
                  unit=unit, **multiplex)


def _command(joint: MitJoint) -> Message:
    n, d = joint.name, joint.direction
    signals = [
        _field(f"{n}_position_target", 7, P_BITS, -joint.p_max_rad, joint.p_max_rad, "rad", d),
        _field(f"{n}_velocity_target", 23, V_BITS, -joint.v_max_rad_s, joint.v_max_rad_s, "rad/s", d),
        _field(f"{n}_kp", 27, KP_BITS, 0.0, joint.kp_max, "N m/rad"),
        _field(f"{n}_kd", 47, KD_BITS, 0.0, joint.kd_max, "N m s/rad"),
        _field(f"{n}_torque_ff", 51, T_BITS, -joint.t_max_nm, joint.t_max_nm, "N m", d),
    ]
    return Message(joint.can_id, f"COMMAND_{n}", COMMAND_LENGTH, signals, senders=["master"],
                   comment="MIT-mode command; FF x7 + FC/FD/FE: enter motor mode / exit / set zero")


def database_for(config: MitConfig) -> Database:
    reply = [Signal("drive_id", 7, 8, byte_order="big_endian", is_signed=False, is_multiplexer=True)]
    for joint in config.joints:
        n, d, mux = joint.name, joint.direction, {"multiplexer_ids": [joint.can_id], "multiplexer_signal": "drive_id"}
        reply += [_field(f"{n}_position", 15, P_BITS, -joint.p_max_rad, joint.p_max_rad, "rad", d, **mux),
                  _field(f"{n}_velocity", 31, V_BITS, -joint.v_max_rad_s, joint.v_max_rad_s, "rad/s", d, **mux),
                  _field(f"{n}_torque", 35, T_BITS, -joint.t_max_nm, joint.t_max_nm, "N m", d, **mux)]
    messages = [_command(joint) for joint in config.joints]
    messages.append(Message(config.master_id, "REPLY", REPLY_LENGTH, reply, senders=[j.name for j in config.joints],
                            comment="MIT-mode reply of the drive whose id is byte 0"))
    return Database(messages, nodes=[Node("master")] + [Node(j.name) for j in config.joints])
