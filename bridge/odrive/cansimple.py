"""ODrive CANSimple (firmware 0.6): arbitration ids, the commands this project uses, their payloads,
axis states and errors. Nothing here knows joints or SI units (bridge.odrive.codec does).

Sources (both MIT, ODrive Robotics):
- the published DBC, odriverobotics/ODrive tools/odrive-cansimple.dbc (VERSION "0.5.6", shipped as
  data/odrive-cansimple-0.5.6.dbc): ids, signal start bits, lengths, types of Set_Axis_State,
  Get_Encoder_Estimates, Set_Controller_Mode, Set_Input_Torque, and Heartbeat's Axis_Error and
  Axis_State;
- the 0.6 layouts generated from ODrive's 0.6 DBC definitions, odriverobotics/ODriveArduino
  src/can_simple_messages.hpp and src/ODriveEnums.h (commit f52eef5d): Heartbeat with
  Procedure_Result at bit 40 and Trajectory_Done_Flag at bit 48 (0.5.6 had error flags there),
  Clear_Errors with 1 byte Identify (0.5.6: no data), and 0.6's error bits (WATCHDOG_TIMER_EXPIRED
  = 0x01000000; 0.5.6: 0x800).
tests/bridge/odrive/test_codec.py checks these against both. That a Get_ message may be requested
with a remote (RTR) frame, the drive answering with the same id, is ODrive's CAN protocol manual
(docs.odriverobotics.com/v/latest/manual/can-protocol.html; 0.5's can_simple.cpp answers
`msg.rtr || msg.len == 0`).

All values little endian; floats IEEE 754 single precision."""

from __future__ import annotations

import struct

NODE_ID_MAX = 0x3F  # 11-bit ids: 6 bits of node id, 5 of command

# command ids (the low 5 bits)
HEARTBEAT = 0x01
SET_AXIS_STATE = 0x07
GET_ENCODER_ESTIMATES = 0x09
SET_CONTROLLER_MODE = 0x0B
SET_INPUT_TORQUE = 0x0E
CLEAR_ERRORS = 0x18

# payloads (struct formats over the whole data field) and data lengths
HEARTBEAT_PAYLOAD = struct.Struct("<IBBBx")  # Axis_Error, Axis_State, Procedure_Result, Trajectory_Done_Flag
SET_AXIS_STATE_PAYLOAD = struct.Struct("<I4x")  # Axis_Requested_State
ENCODER_ESTIMATES_PAYLOAD = struct.Struct("<ff")  # Pos_Estimate (turns), Vel_Estimate (turns/s)
SET_CONTROLLER_MODE_PAYLOAD = struct.Struct("<II")  # Control_Mode, Input_Mode
SET_INPUT_TORQUE_PAYLOAD = struct.Struct("<f4x")  # Input_Torque (N m at the motor)
CLEAR_ERRORS_PAYLOAD = struct.Struct("<B")  # Identify (0: do not blink the LED)
LENGTHS = {HEARTBEAT: 8, SET_AXIS_STATE: 8, GET_ENCODER_ESTIMATES: 8, SET_CONTROLLER_MODE: 8,
           SET_INPUT_TORQUE: 8, CLEAR_ERRORS: 1}

# ODrive.AxisState
AXIS_STATE_UNDEFINED = 0
AXIS_STATE_IDLE = 1
AXIS_STATE_CLOSED_LOOP_CONTROL = 8
AXIS_STATE_NAMES = {0: "UNDEFINED", 1: "IDLE", 2: "STARTUP_SEQUENCE", 3: "FULL_CALIBRATION_SEQUENCE",
                    4: "MOTOR_CALIBRATION", 6: "ENCODER_INDEX_SEARCH", 7: "ENCODER_OFFSET_CALIBRATION",
                    8: "CLOSED_LOOP_CONTROL"}
# ODrive.Controller.ControlMode, InputMode
CONTROL_MODE_TORQUE_CONTROL = 1
INPUT_MODE_PASSTHROUGH = 1

# ODrive.Error (0.6): the bits this project raises or names
ERROR_NONE = 0
ERROR_INITIALIZING = 0x00000001
ERROR_MISSING_INPUT = 0x00000040
ERROR_WATCHDOG_TIMER_EXPIRED = 0x01000000
ERROR_CALIBRATION_ERROR = 0x40000000
ERROR_NAMES = {0x1: "INITIALIZING", 0x2: "SYSTEM_LEVEL", 0x4: "TIMING_ERROR", 0x8: "MISSING_ESTIMATE",
               0x10: "BAD_CONFIG", 0x20: "DRV_FAULT", 0x40: "MISSING_INPUT", 0x100: "DC_BUS_OVER_VOLTAGE",
               0x200: "DC_BUS_UNDER_VOLTAGE", 0x400: "DC_BUS_OVER_CURRENT", 0x800: "DC_BUS_OVER_REGEN_CURRENT",
               0x1000: "CURRENT_LIMIT_VIOLATION", 0x2000: "MOTOR_OVER_TEMP", 0x4000: "INVERTER_OVER_TEMP",
               0x8000: "VELOCITY_LIMIT_VIOLATION", 0x10000: "POSITION_LIMIT_VIOLATION",
               0x01000000: "WATCHDOG_TIMER_EXPIRED", 0x02000000: "ESTOP_REQUESTED", 0x04000000: "SPINOUT_DETECTED",
               0x08000000: "BRAKE_RESISTOR_DISARMED", 0x10000000: "THERMISTOR_DISCONNECTED",
               0x40000000: "CALIBRATION_ERROR"}


def arbitration_id(node_id: int, cmd_id: int) -> int:
    """node_id << 5 | cmd_id (the CANSimple 11-bit id)."""
    return node_id << 5 | cmd_id


def split_id(can_id: int) -> tuple[int, int]:
    """(node id, command id) of an 11-bit CANSimple id."""
    return can_id >> 5, can_id & 0x1F


def error_text(error: int) -> str:
    """'WATCHDOG_TIMER_EXPIRED | ...' of an axis error word."""
    names = [ERROR_NAMES.get(1 << bit, f"0x{1 << bit:08X}") for bit in range(32) if error >> bit & 1]
    return " | ".join(names) or "NONE"


def state_text(state: int) -> str:
    return AXIS_STATE_NAMES.get(state, str(state))
