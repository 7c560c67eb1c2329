"""The virtual MIT-mode drives' own behaviour (impedance, set zero, out of motor mode) and the drive
file's checks."""

from __future__ import annotations

import dataclasses

import can
import numpy as np
import pytest

from bridge.drive_config import DriveConfigError, load_drive_config
from bridge.inprocess import InProcessBus
from bridge.mit import codec as wire
from bridge.mit.config import Impedance
from tests.bridge.mit.conftest import mit_file


def test_the_impedance_option_holds_the_arm_with_no_controller_torque(paper, mit):
    """kp, kd and targets from the drive file act inside the drives: with zero torque from the
    controller the arm settles at the targets, off by the gravity torque over kp; the commands carry them."""
    targets, kp, kd = (0.3, 2.0), 400.0, 5.0
    joints = tuple(dataclasses.replace(j, impedance=Impedance(kp=kp, kd=kd, position_rad=t))
                   for j, t in zip(mit.joints, targets))
    config = dataclasses.replace(mit, joints=joints)
    with InProcessBus(paper.with_duration(8.0), config) as setup:
        sniffer = setup.open_peer()
        try:
            master = setup.master
            master.start(0.0)
            for _ in range(8000):
                sample = master.read()
                master.write(np.zeros(2))
            command = next(m for m in iter(lambda: sniffer.recv(0.0), None)
                           if m.arbitration_id == 1 and bytes(m.data) not in wire.SPECIAL)
        finally:
            sniffer.shutdown()
    p, v, kp_int, kd_int, _ = wire.unpack_command(command.data)
    assert (kp_int, kd_int) == (int(kp * 4095 / 500), 4095)
    assert p == int((0.3 + 12.5) * 65535 / 25)
    error = np.abs(sample.q - targets)
    # held near the targets (paper.q0 is [0.2, 2.1]; the disturbance of eq. (24) keeps it moving a little)
    assert np.all(error < 0.08) and np.all(np.abs(sample.qdot) < 0.2)
    assert np.any(error > 0.001)  # by a spring against gravity, not exactly


def test_set_zero_and_commands_out_of_motor_mode(paper, mit):
    with InProcessBus(paper, mit) as setup:
        peer = setup.open_peer()  # a second master on the bus
        try:
            peer.send(can.Message(arbitration_id=2, data=bytes(8), is_extended_id=False))  # before enter
            assert setup.drives.report.ignored_commands == 1 and peer.recv(0.0) is None
            peer.send(can.Message(arbitration_id=2, data=wire.ENTER_MOTOR_MODE, is_extended_id=False))
            before = wire.unpack_reply(peer.recv(0.0).data)
            peer.send(can.Message(arbitration_id=2, data=wire.SET_ZERO, is_extended_id=False))
            after = wire.unpack_reply(peer.recv(0.0).data)
            peer.send(can.Message(arbitration_id=2, data=wire.EXIT_MOTOR_MODE, is_extended_id=False))
            exited = peer.recv(0.0)
        finally:
            peer.shutdown()
        released = setup.drives.all_released
    # the elbow starts at 2.1 rad, mirrored: -2.1 in the drive's sense; zero: the middle of the field
    assert before[0] == 2 and before[1] == int((-2.1 + 12.5) * 65535 / 25)
    assert after[1] == 32767 and setup.drives.report.zeroed == 1
    assert exited is not None and released


@pytest.mark.parametrize("key, value, problem", [
    ("can_id", "0", "joints[0].can_id: must be >= 1, got 0"),
    ("master_id", "2", "joints[1].can_id: CAN id 2 is the master_id the drives reply on"),
    ("master_id", "0x800", "master_id: must be an 11-bit CAN id (<= 0x7FF), got 2048"),
    ("v_max_rad_s", "-1.0", "joints[0].v_max_rad_s: must be > 0.0, got -1.0"),
    ("reply_timeout_ms", "0", "timing.reply_timeout_ms: must be >= 1, got 0"),
    ("# impedance", "{ kp = 600.0, kd = 1.0 }", "joints[0].impedance.kp: 600 is beyond the field's limit 500"),
])
def test_a_bad_drive_file_is_one_clear_line(tmp_path, key, value, problem):
    path = mit_file(tmp_path, {key: value})
    if key == "# impedance":
        path.write_text(path.read_text().replace(f"{key} = {value}", f"impedance = {value}"))
    with pytest.raises(DriveConfigError) as error:
        load_drive_config(path)
    assert str(error.value) == f"{path}: {problem}"


def test_a_cia402_key_in_an_mit_file_is_refused(tmp_path):
    path = mit_file(tmp_path, {"can_id": "1\nnode_id = 1"})
    with pytest.raises(DriveConfigError, match=r"joints\[0\].node_id: unknown key"):
        load_drive_config(path)
