"""A DBC of a setup's ODrive frames, made with cantools: per joint (one axis, its node id) the six
CANSimple messages this project uses, in ODrive's own names, layouts and wire units (turns, turns/s,
N m at the motor: scale 1, as ODrive's published DBC has them; a comment gives the joint scaling).
Messages are named JOINT_Message (ODrive's DBC: AxisN_Message). Written by

    python -m bridge.dbc bridge/drives/odrive_two_link.toml OUT.dbc
"""

from __future__ import annotations

import math

from cantools.database.can import Database, Message, Node, Signal
from cantools.database.conversion import BaseConversion

from bridge.odrive import cansimple as cs
from bridge.odrive.config import OdriveConfig, OdriveJoint

HEARTBEAT_CHOICES = {"Axis_State": cs.AXIS_STATE_NAMES, "Axis_Error": cs.ERROR_NAMES}


def _signal(name: str, start: int, length: int, is_float: bool = False, unit: str | None = None,
            choices: dict | None = None, comment: str | None = None) -> Signal:
    return Signal(name, start, length, byte_order="little_endian", is_signed=False,
                  conversion=BaseConversion.factory(scale=1, offset=0, choices=choices, is_float=is_float),
                  unit=unit, comment=comment)


def _messages(joint: OdriveJoint) -> list[Message]:
    n, name = joint.node_id, joint.name
    rad_per_turn = joint.direction * 2 * math.pi / joint.gear_ratio
    joint_nm_per_motor_nm = joint.direction * joint.gear_ratio

    def message(cmd: int, title: str, signals: list[Signal], sender: str) -> Message:
        return Message(cs.arbitration_id(n, cmd), f"{name}_{title}", cs.LENGTHS[cmd], signals, senders=[sender])

    return [
        message(cs.HEARTBEAT, "Heartbeat", [
            _signal("Axis_Error", 0, 32, choices=cs.ERROR_NAMES),
            _signal("Axis_State", 32, 8, choices=cs.AXIS_STATE_NAMES),
            _signal("Procedure_Result", 40, 8),
            _signal("Trajectory_Done_Flag", 48, 1)], name),
        message(cs.SET_AXIS_STATE, "Set_Axis_State", [
            _signal("Axis_Requested_State", 0, 32, choices=cs.AXIS_STATE_NAMES)], "master"),
        message(cs.GET_ENCODER_ESTIMATES, "Get_Encoder_Estimates", [
            _signal("Pos_Estimate", 0, 32, True, "rev", comment=f"motor turns; joint rad = turns x {rad_per_turn!r}"),
            _signal("Vel_Estimate", 32, 32, True, "rev/s",
                    comment=f"motor turns/s; joint rad/s = turns/s x {rad_per_turn!r}")], name),
        message(cs.SET_CONTROLLER_MODE, "Set_Controller_Mode", [
            _signal("Control_Mode", 0, 32), _signal("Input_Mode", 32, 32)], "master"),
        message(cs.SET_INPUT_TORQUE, "Set_Input_Torque", [
            _signal("Input_Torque", 0, 32, True, "Nm",
                    comment=f"motor N m; joint N m = motor N m x {joint_nm_per_motor_nm!r}")], "master"),
        message(cs.CLEAR_ERRORS, "Clear_Errors", [_signal("Identify", 0, 8)], "master"),
    ]


def database_for(config: OdriveConfig) -> Database:
    messages = [m for joint in config.joints for m in _messages(joint)]
    return Database(messages, nodes=[Node("master")] + [Node(j.name) for j in config.joints])
