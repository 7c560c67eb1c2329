"""The MIT-mode codec: the published float_to_uint / uint_to_float on hand-computed wire bytes, the
DBC's bit layout against them, round trips within one step, and the master's torque clamp."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bridge import protocols
from bridge.mit import codec as wire
from bridge.mit.codec import MitCodec


def test_a_pure_torque_command_is_the_published_bytes(mit):
    shoulder = mit.joints[0]  # +-12.5 rad, +-2.5 rad/s, +-250 N m, kp 0..500, kd 0..5
    p, v, kp, kd = MitCodec(mit.joints).impedance_fields(shoulder)
    # 10 N m: (10 + 250) * 4095 / 500 = 2129.4 -> 2129 = 0x851; 0 rad: 32767.5 -> 0x7FFF; 0 rad/s: 2047.5 -> 0x7FF
    (t,) = MitCodec(mit.joints[:1]).torque_to_wire([10.0])
    assert (p, v, kp, kd, t) == (0x7FFF, 0x7FF, 0, 0, 0x851)
    assert wire.pack_command(p, v, kp, kd, t) == bytes.fromhex("7FFF7FF000000851")


def test_every_field_of_a_command_and_a_reply_is_where_the_protocol_puts_it(mit):
    lo_hi = [(-12.5, 12.5, 16), (-2.5, 2.5, 12), (0.0, 500.0, 12), (0.0, 5.0, 12), (-250.0, 250.0, 12)]
    values = (1.0, -0.5, 100.0, 1.0, -20.0)
    # 35388.9 -> 0x8A3C, 1638 -> 0x666, 819 -> 0x333, 819 -> 0x333, 1883.7 -> 0x75B
    ints = [wire.float_to_uint(x, lo, hi, bits) for x, (lo, hi, bits) in zip(values, lo_hi)]
    assert ints == [0x8A3C, 0x666, 0x333, 0x333, 0x75B]
    command = wire.pack_command(*ints)
    assert command == bytes.fromhex("8A3C666333 33375B".replace(" ", ""))
    assert wire.unpack_command(command) == tuple(ints)
    reply = wire.pack_reply(2, 0x8A3C, 0x666, 0x75B)
    assert reply == bytes.fromhex("028A3C66675B") and wire.unpack_reply(reply) == (2, 0x8A3C, 0x666, 0x75B)
    assert wire.uint_to_float(0x8A3C, -12.5, 12.5, 16) == 0x8A3C * 25.0 / 65535.0 - 12.5


def test_the_dbc_decodes_the_frames_as_the_codec(mit):
    db = protocols.get("mit").database(mit)
    codec = MitCodec(mit.joints)
    decoded = db.decode_message(mit.master_id, bytes.fromhex("028A3C66675B"))
    assert decoded["drive_id"] == 2
    # the elbow is mirrored (direction -1): joint values are the drive's negated
    assert decoded["elbow_position"] == pytest.approx(codec.position_from_wire(1, 0x8A3C), abs=1e-9)
    assert decoded["elbow_velocity"] == pytest.approx(codec.velocity_from_wire(1, 0x666), abs=1e-9)
    assert decoded["elbow_torque"] == pytest.approx(codec.torque_nm(1, 0x75B), abs=1e-9)
    command = db.decode_message(1, bytes.fromhex("8A3C66633333375B"))
    assert command["shoulder_kp"] == pytest.approx(0x333 * 500 / 4095)
    assert command["shoulder_torque_ff"] == pytest.approx(0x75B * 500 / 4095 - 250)
    assert command["shoulder_position_target"] == pytest.approx(0x8A3C * 25 / 65535 - 12.5)


def test_the_state_round_trip_truncates_within_one_step(mit):
    codec = MitCodec(mit.joints)
    rng = np.random.default_rng(1)
    q, qdot = rng.uniform(-12, 12, (500, 2)), rng.uniform(-2.4, 2.4, (500, 2))
    for qk, vk in zip(q, qdot):
        q_wire, v_wire = codec.quantize_state(qk, vk)
        for j, d in enumerate((1, -1)):  # in the drive's sense the decode is at or below the value
            assert 0 <= d * (qk[j] - q_wire[j]) < codec.position_step(j) + 1e-12
            assert 0 <= d * (vk[j] - v_wire[j]) < codec.velocity_step(j) + 1e-12


def test_out_of_range_values_saturate_to_the_fields_ends(mit):
    codec = MitCodec(mit.joints)
    assert codec.state_to_wire([20.0, 20.0], [-9.0, -9.0]) == ([0xFFFF, 0], [0, 0xFFF])
    assert codec.torque_to_wire([1e6, 1e6]) == [0xFFF, 0]


def test_zero_torque_is_not_on_the_grid(mit):
    """The symmetric 12-bit field has no zero: 0 N m goes as 2047, which decodes to -T_MAX / 4095."""
    codec = MitCodec(mit.joints)
    assert codec.torque_to_wire([0.0, 0.0]) == [2047, 2047]
    assert np.allclose(codec.torque_from_wire([2047, 2047]), [-250 / 4095, 250 / 4095])


@pytest.mark.parametrize("limit", [(20.0, 8.0), (249.9, 0.5)])
def test_the_clamp_never_puts_more_than_the_limit_on_the_wire(mit, limit):
    codec = MitCodec(mit.joints, limit)
    taus = np.linspace(-400, 400, 4001)
    for tau in taus:
        wire, clamped = codec.limit_torque(codec.torque_to_wire([tau, tau]))
        applied = codec.torque_from_wire(wire)
        assert np.all(np.abs(applied) <= limit)
        for lim, c in zip(limit, clamped):  # a step is 0.122 N m
            assert c if abs(tau) > lim + 0.123 else (not c if abs(tau) < lim - 0.123 else True)
    assert np.all(codec.torque_limit_nm <= limit) and np.all(codec.torque_limit_nm > np.array(limit) - 0.123)


def test_a_limit_below_one_step_is_refused(mit):
    with pytest.raises(ValueError, match="below one step of its torque field"):
        MitCodec(mit.joints, (0.01, 0.01))


def test_the_direct_loop_codec_refuses_an_impedance(mit):
    from bridge.mit.config import Impedance

    joints = (dataclasses.replace(mit.joints[0], impedance=Impedance(kp=10.0, kd=0.5)), mit.joints[1])
    with pytest.raises(ValueError, match="impedance acts inside the drive"):
        protocols.get("mit").codec(dataclasses.replace(mit, joints=joints))


def test_the_shipped_dbc_is_the_shipped_drive_files(mit):
    from bridge.mit.dbc import SHIPPED_DBC

    assert SHIPPED_DBC.read_bytes() == protocols.get("mit").database(mit).as_dbc_string().encode()
