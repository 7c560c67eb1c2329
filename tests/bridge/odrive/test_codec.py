"""The ODrive codec and DBC against ODrive's published definitions and hand-computed bytes."""

from __future__ import annotations

import math
import struct

import cantools
import numpy as np
import pytest

from bridge import protocols
from bridge.busload import BusLoadError, cycle_load
from bridge.drive_config import DriveConfigError, load_drive_config
from bridge.odrive import cansimple as cs
from bridge.odrive.codec import OdriveCodec, f32
from tests.bridge.odrive.conftest import ODRIVE_FILE, ROOT

PUBLISHED_DBC = ROOT / "bridge" / "odrive" / "data" / "odrive-cansimple-0.5.6.dbc"
# messages whose layout firmware 0.6 kept from the published 0.5.6 DBC (ODriveArduino's
# src/can_simple_messages.hpp, generated from ODrive's 0.6 DBC definitions, has the same)
UNCHANGED = ("Set_Axis_State", "Get_Encoder_Estimates", "Set_Controller_Mode", "Set_Input_Torque")
# firmware 0.6 layouts that differ from 0.5.6, from odriverobotics/ODriveArduino
# src/can_simple_messages.hpp (commit f52eef5d, MIT): (cmd id, length, [(signal, start, length)])
FIRMWARE_0_6 = {
    "Heartbeat": (0x001, 8, [("Axis_Error", 0, 32), ("Axis_State", 32, 8), ("Procedure_Result", 40, 8),
                             ("Trajectory_Done_Flag", 48, 1)]),
    "Clear_Errors": (0x018, 1, [("Identify", 0, 8)]),
}


def layout(message) -> tuple:
    signals = sorted((s.name, s.start, s.length, s.byte_order, s.is_signed, s.is_float, s.scale, s.offset)
                     for s in message.signals)
    return message.frame_id, message.length, signals


@pytest.fixture(scope="module")
def database(odrive):
    return protocols.for_config(odrive).database(odrive)


def test_the_messages_match_odrives_published_dbc(odrive, database):
    published = cantools.database.load_file(PUBLISHED_DBC)
    for joint in odrive.joints:
        for title in UNCHANGED:
            ours = database.get_message_by_name(f"{joint.name}_{title}")
            theirs = published.get_message_by_name(f"Axis{joint.node_id}_{title}")
            assert layout(ours) == layout(theirs), title
        ours = database.get_message_by_name(f"{joint.name}_Heartbeat")
        theirs = published.get_message_by_name(f"Axis{joint.node_id}_Heartbeat")
        for name in ("Axis_Error", "Axis_State"):  # kept in 0.6; the flags after them changed
            assert layout(ours)[:2] == layout(theirs)[:2]
            assert [s for s in layout(ours)[2] if s[0] == name] == [s for s in layout(theirs)[2] if s[0] == name]


def test_the_0_6_changes_match_odrives_0_6_definitions(odrive, database):
    for joint in odrive.joints:
        for title, (cmd, length, signals) in FIRMWARE_0_6.items():
            message = database.get_message_by_name(f"{joint.name}_{title}")
            assert message.frame_id == joint.node_id << 5 | cmd and message.length == length
            assert sorted((s.name, s.start, s.length) for s in message.signals) == sorted(signals)
    assert cs.ERROR_WATCHDOG_TIMER_EXPIRED == 0x01000000  # ODriveEnums.h ODRIVE_ERROR_WATCHDOG_TIMER_EXPIRED


def test_arbitration_ids_as_odrives_documentation_computes_them():
    assert cs.arbitration_id(0x01, 0x0C) == 0x2C  # docs/can-protocol.rst's example
    assert cs.arbitration_id(2, cs.GET_ENCODER_ESTIMATES) == 0x49
    assert cs.arbitration_id(63, cs.CLEAR_ERRORS) == 0x7F8
    assert cs.split_id(0x2E) == (1, cs.SET_INPUT_TORQUE)


def test_hand_computed_bytes(odrive, database):
    codec = OdriveCodec(odrive.joints)  # gear 50 both; the elbow mirrored
    # a joint torque of 25 N m is 0.5 N m at the motor: float32 0x3F000000 (elbow: -0.5, 0xBF000000)
    wire = codec.torque_to_wire([25.0, 25.0])
    assert [cs.SET_INPUT_TORQUE_PAYLOAD.pack(w).hex() for w in wire] == ["0000003f00000000", "000000bf00000000"]
    # one motor turn is 2 pi / 50 rad at the joint; 2 turns/s is 4 pi / 50 rad/s
    turns, turns_s = codec.state_to_wire([2 * math.pi / 50, 0.0], [4 * math.pi / 50, 0.0])
    assert cs.ENCODER_ESTIMATES_PAYLOAD.pack(turns[0], turns_s[0]).hex() == "0000803f00000040"
    assert database.decode_message(0x29, bytes.fromhex("0000803f00000040")) == {"Pos_Estimate": 1.0,
                                                                                 "Vel_Estimate": 2.0}
    assert cs.HEARTBEAT_PAYLOAD.pack(cs.ERROR_WATCHDOG_TIMER_EXPIRED, cs.AXIS_STATE_IDLE, 0, 0).hex() == \
        "0000000101000000"
    assert cs.SET_CONTROLLER_MODE_PAYLOAD.pack(1, 1).hex() == "0100000001000000"
    assert cs.SET_AXIS_STATE_PAYLOAD.pack(8).hex() == "0800000000000000"


def test_float32_quantization_is_seen_and_kept(odrive):
    codec = OdriveCodec(odrive.joints)
    q, qdot = np.array([0.1, -1.3]), np.array([0.7, 0.05])
    q_wire, qdot_wire = codec.quantize_state(q, qdot)
    assert not np.array_equal(q_wire, q) and np.allclose(q_wire, q, rtol=1e-7, atol=0)
    turns = [t for t in codec.state_to_wire(q, qdot)[0]]
    assert all(struct.unpack("<f", struct.pack("<f", t))[0] == t for t in turns)  # exactly float32
    assert codec.quantize_state(q_wire, qdot_wire)[0].tolist() == q_wire.tolist()  # idempotent
    assert codec.state_to_wire([1e40], [0.0])[0] == [math.inf]  # beyond float32: infinite, refused later


def test_the_torque_limit_is_the_tighter_one_and_exact_on_the_joint_side(odrive):
    joints = odrive.joints
    assert OdriveCodec(joints).motor_torque_limit_nm == [4.0, 4.0]  # the drive file's
    codec = OdriveCodec(joints, torque_limit_nm=(20.0, 300.0))
    shoulder, elbow = codec.motor_torque_limit_nm
    assert elbow == 4.0  # 300 N m at the joint is more than the drive gives
    assert shoulder * 50 <= 20.0 and f32(shoulder) == shoulder
    above = float(np.nextafter(np.float32(shoulder), np.float32(1)))
    assert above * 50 > 20.0  # the largest float32 within the limit
    limited, clamped = codec.limit_torque(codec.torque_to_wire([1e6, -1e6]))
    assert limited == [shoulder, 4.0] and clamped == [True, True]
    assert np.all(np.abs(codec.torque_from_wire(limited)) <= [20.0, 200.0])


def test_load_and_file_checks(odrive, tmp_path):
    protocol = protocols.for_config(odrive)
    load = cycle_load(protocol.cycle_frame_lengths(odrive), 1e-3, odrive.bitrate)
    assert load.frames_per_cycle == 6 and load.bits_per_cycle == 2 * (55 + 135 + 135)  # RTR, reply, torque
    text = ODRIVE_FILE.read_text()
    six = text + "\n".join(f'[[joints]]\nname = "j{n}"\nnode_id = {n}\ngear_ratio = 10.0\ntorque_limit_nm = 1.0\n'
                           f'position_limit_rad = 6.3\nvelocity_limit_rad_s = 20.0\n' for n in range(3, 7))
    path = tmp_path / "six.toml"
    path.write_text(six)
    config = load_drive_config(path)
    six_load = cycle_load(protocol.cycle_frame_lengths(config), 1e-3, config.bitrate)
    assert round(six_load.percent) == 195  # 6 joints at 1 kHz need more than 1 Mbit/s
    from bridge.lockstep import LockstepBus

    bus = LockstepBus("odrive-load-check")
    try:
        with pytest.raises(BusLoadError, match="195 % of 1000 kbit/s"):
            protocol.master(bus, config, 1e-3, actuation="immediate", mode="lockstep")
    finally:
        bus.shutdown()
    for old, new, key in (("node_id = 2", "node_id = 1", "joints[1].node_id"),
                          ("node_id = 2", "node_id = 64", "joints[1].node_id"),
                          ("heartbeat_timeout_ms = 350", "heartbeat_timeout_ms = 5", "timing.heartbeat_timeout_ms"),
                          ("gear_ratio = 50.0", "gear_ratio = 0.0", "joints[0].gear_ratio")):
        assert old in text
        path.write_text(text.replace(old, new, 1))
        with pytest.raises(DriveConfigError) as error:
            load_drive_config(path)
        assert error.value.key == key


def test_the_dbc_written_by_bridge_dbc_keeps_the_layouts(odrive, database, tmp_path):
    from bridge.dbc import main

    out = tmp_path / "odrive.dbc"
    assert main([str(ODRIVE_FILE), str(out)]) == 0
    written = cantools.database.load_file(out)
    assert sorted(layout(m) for m in written.messages) == sorted(layout(m) for m in database.messages)
    assert len(written.messages) == 12  # six messages per axis
