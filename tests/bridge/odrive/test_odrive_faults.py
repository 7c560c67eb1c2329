"""The ODrive fault suite: missing replies and heartbeats, a silent master (the axis watchdog), a
drive that is not there or refuses closed loop, forged frames counted, implausible estimates,
torques over the limit or not finite never on the wire, and the safe state on stop."""

from __future__ import annotations

import math
import time

import can
import numpy as np
import pytest

from bridge.inprocess import InProcessBus
from bridge.lockstep import LockstepBus
from bridge.odrive import cansimple as cs
from bridge.odrive.master import OdriveMaster
from bridge.protocols import DriveSetupError
from bridge.timing import PeriodError
from core.hardware import SafeStop
from tests.bridge.conftest import LossyBus, run
from tests.bridge.odrive.conftest import drain, with_timing

IDLE = [cs.AXIS_STATE_IDLE] * 2
CLOSED = [cs.AXIS_STATE_CLOSED_LOOP_CONTROL] * 2
ESTIMATES_1, ESTIMATES_2 = 0x29, 0x49  # node 1 and 2, Get_Encoder_Estimates
TORQUE_IDS = {0x2E, 0x4E}  # Set_Input_Torque of node 1 and 2


def periods(master, n: int, tau=(0.0, 0.0)) -> list:
    samples = []
    for _ in range(n):
        samples.append(master.read())
        master.write(np.array(tau, dtype=float))
    return samples


def frame(can_id: int, data: bytes = bytes(8), **kwargs) -> can.Message:
    return can.Message(arbitration_id=can_id, data=data, is_extended_id=kwargs.pop("is_extended_id", False), **kwargs)


def settle(drives, states, timeout_s: float = 1.0) -> None:
    deadline = time.monotonic() + timeout_s
    while drives.states() != states and time.monotonic() < deadline:
        time.sleep(0.005)


def test_a_missing_reply_stops_the_run_safely(paper, odrive):
    config = with_timing(odrive, reply_timeout_ms=50)
    lossy = lambda bus: LossyBus(bus, lambda msg, n: msg.arbitration_id == ESTIMATES_2 and n >= 100)  # noqa: E731
    with InProcessBus(paper.with_duration(2.0), config, wrap_drive_bus=lossy) as setup:
        started = time.monotonic()
        result = run(paper.with_duration(2.0), setup.master)
        elapsed = time.monotonic() - started
        states, torque = setup.drives.states(), setup.drives.applied_torque_nm()
    assert "no Get_Encoder_Estimates reply from joint 'elbow' (node 2) within 50 ms" in result.safe_stop
    assert result.trace.length == 100 and elapsed < 1.5
    assert states == IDLE and torque.tolist() == [0.0, 0.0]  # stop(): zero torque, IDLE


def test_a_lost_heartbeat_stops_the_run_safely(paper, odrive):
    config = with_timing(odrive, heartbeat_timeout_ms=100)
    lossy = lambda bus: LossyBus(bus, lambda msg, n: msg.arbitration_id == 0x21 and n >= 5)  # noqa: E731
    with InProcessBus(paper, config, wrap_drive_bus=lossy) as setup:
        started = time.monotonic()
        result = run(paper, setup.master)
        elapsed = time.monotonic() - started
    assert "heartbeat of joint 'shoulder' (node 1) lost: none for" in result.safe_stop
    assert 0 < result.trace.length < paper.n_steps and elapsed < 3.0


def test_a_silent_master_trips_the_axis_watchdog_and_a_restart_clears_it(paper, odrive):
    config = with_timing(odrive, watchdog_timeout_ms=50)
    with InProcessBus(paper, config) as setup:
        master, drives = setup.master, setup.drives
        master.start(0.0)
        periods(master, 10, tau=(5.0, 5.0))
        assert drives.states() == CLOSED and np.any(drives.applied_torque_nm() != 0)
        settle(drives, IDLE)  # the master goes silent
        assert drives.states() == IDLE and drives.applied_torque_nm().tolist() == [0.0, 0.0]
        assert drives.errors() == [cs.ERROR_WATCHDOG_TIMER_EXPIRED] * 2
        assert [f.error for f in drives.report.faults] == [cs.ERROR_WATCHDOG_TIMER_EXPIRED] * 2
        time.sleep(0.05)  # heartbeats with the error are on their way
        with pytest.raises(SafeStop, match="reports axis error WATCHDOG_TIMER_EXPIRED .state IDLE"):
            periods(master, 1)
        master.start(0.0)  # a start is a reset: Clear_Errors, then closed loop again
        assert drives.errors() == [0, 0] and drives.states() == CLOSED
        first = periods(master, 5)[0]  # a new session: the plant reset at t = 0
        assert first.t == 0.0 and np.allclose(first.q, [0.2, 2.1], rtol=0, atol=1e-6)
        master.close()


def test_a_drive_that_is_not_there_is_one_clear_line(odrive):
    bus = LockstepBus("odrive-nobody")
    try:
        master = OdriveMaster(bus, odrive, 1e-3, startup_timeout_s=0.3, bus_name="lockstep:odrive-nobody")
        with pytest.raises(DriveSetupError, match=r"joint 'shoulder' \(node 1\) did not send a heartbeat: is the "
                                                  r"drive there\? within 0.3 s on lockstep:odrive-nobody \(no heartbeat\)"):
            master.start(0.0)
    finally:
        bus.shutdown()


def test_an_axis_refusing_closed_loop_is_one_clear_line(paper, odrive):
    no_mode = lambda bus: LossyBus(bus, lambda msg, n: msg.arbitration_id & 0x1F == cs.SET_CONTROLLER_MODE)  # noqa: E731
    with InProcessBus(paper, odrive, wrap_master_bus=no_mode) as setup:  # the virtual axes do torque control only
        setup.master.startup_timeout_s = 0.5  # a refusal is judged at the time-out (tests/bridge/odrive/test_odrive_startup.py)
        with pytest.raises(DriveSetupError, match="did not report CLOSED_LOOP_CONTROL without error within 0.5 s "
                                                  r"on .* \(heartbeat: IDLE, axis error NONE\)"):
            setup.master.start(0.0)
        assert setup.drives.states() == IDLE


def test_forged_frames_are_counted_and_change_nothing(paper, odrive):
    def samples(forge: bool):
        with InProcessBus(paper, odrive) as setup:
            setup.master.start(0.0)
            out = periods(setup.master, 5, tau=(3.0, -2.0))
            if forge:
                peer = setup.open_peer()
                for msg in (frame(1 << 5 | 0x1F),  # a command these axes do not take
                            frame(9 << 5 | cs.GET_ENCODER_ESTIMATES),  # another node's
                            frame(0x29, is_extended_id=True),  # an extended id
                            frame(0x21, None, is_remote_frame=True, dlc=8),  # a remote heartbeat
                            frame(0x2E, bytes(4)),  # Set_Input_Torque, 4 bytes
                            frame(ESTIMATES_2, bytes.fromhex("0000803f00000000"))):  # estimates nobody asked for
                    peer.send(msg)
                peer.shutdown()
            out += periods(setup.master, 5, tau=(3.0, -2.0))
            return out, setup.master.wire.as_dict(), setup.drives.report.wire.as_dict()

    clean, _, _ = samples(False)
    forged, master_wire, drive_wire = samples(True)
    for a, b in zip(clean, forged):
        assert a.t == b.t and np.array_equal(a.q, b.q) and np.array_equal(a.qdot, b.qdot)
    # the 4-byte torque has the master's id and the unasked estimates the drive's: neither sent it
    assert master_wire == {"unknown_id": 1, "unexpected_node": 1, "wrong_length": 0, "malformed": 1,
                           "unsupported_frame": 2, "own_echo": 0, "forged_own_id": 1}
    assert drive_wire == {"unknown_id": 2, "unexpected_node": 1, "wrong_length": 1, "malformed": 0,
                          "unsupported_frame": 1, "own_echo": 0, "forged_own_id": 1}


class AlteringBus(LossyBus):
    """Replaces the data of the n-th reply of joint 1 (node 1)."""

    def __init__(self, bus, n: int, data: bytes):
        super().__init__(bus, lambda msg, k: False)
        self._n, self._data = n, data

    def send(self, msg, timeout=None):
        if msg.arbitration_id == ESTIMATES_1 and not msg.is_remote_frame:
            k = self._sent.get("replies", 0)
            self._sent["replies"] = k + 1
            if k == self._n:
                msg = frame(ESTIMATES_1, self._data)
        super().send(msg, timeout)


@pytest.mark.parametrize(("values", "text"), [
    ((math.nan, 0.0), "sent a non-finite encoder estimate (nan turns"),
    ((0.5, math.inf), "sent a non-finite encoder estimate"),
    ((100.0, 0.0), "estimate 12.5664 rad is beyond its position limit"),
    ((1.6, 200.0), "estimate 25.1327 rad/s is beyond its velocity limit"),
    ((5.0, 0.0), "position estimate jumped 0.42"),  # from 1.6 turns, the velocities near zero
])
def test_implausible_estimates_stop_the_run_safely(paper, odrive, values, text):
    data = cs.ENCODER_ESTIMATES_PAYLOAD.pack(*values)
    altering = lambda bus: AlteringBus(bus, 50, data)  # noqa: E731
    scenario = paper.with_duration(0.5)
    with InProcessBus(scenario, odrive, wrap_drive_bus=altering) as setup:
        result = run(scenario, setup.master)
        states = setup.drives.states()
    assert text in (result.safe_stop or ""), result.safe_stop
    assert result.safe_stop.startswith("t = 0.050000 s: joint 'shoulder' (node 1)")
    assert result.trace.length == 50 and states == IDLE


def test_over_limit_and_non_finite_torques_never_reach_the_wire(paper, odrive):
    with InProcessBus(paper, odrive) as setup:
        master, drives = setup.master, setup.drives
        master.start(0.0)
        listener = setup.open_peer()
        try:
            periods(master, 2, tau=(1e6, -1e6))
            sent = [cs.SET_INPUT_TORQUE_PAYLOAD.unpack(m.data)[0] for m in drain(listener)
                    if m.arbitration_id in TORQUE_IDS]
            assert sent == [4.0, 4.0] * 2  # the drive file's 4 N m at the motor (the elbow is mirrored)
            assert master.clamped_commands == 2 and drives.report.clamped == [0, 0]
            master.read()
            with pytest.raises(SafeStop, match="non-finite torque"):
                master.write(np.array([math.nan, 0.0]))
            assert [m for m in drain(listener) if m.arbitration_id in TORQUE_IDS] == []
            # frames from elsewhere: the drive clamps and refuses on its own
            listener.send(frame(0x2E, cs.SET_INPUT_TORQUE_PAYLOAD.pack(100.0)))
            assert drives.report.clamped == [1, 0] and drives.applied_torque_nm()[0] == 200.0
            listener.send(frame(0x2E, cs.SET_INPUT_TORQUE_PAYLOAD.pack(math.nan)))
            assert drives.report.refused_torques == [1, 0] and drives.applied_torque_nm()[0] == 0.0
        finally:
            listener.shutdown()


def test_stop_sends_zero_torque_then_idle(paper, odrive):
    with InProcessBus(paper, odrive) as setup:
        setup.master.start(0.0)
        periods(setup.master, 3, tau=(10.0, 5.0))
        listener = setup.open_peer()
        try:
            setup.master.stop()
            sent = [(m.arbitration_id, bytes(m.data)) for m in drain(listener)]
        finally:
            listener.shutdown()
        assert sent == [(0x2E, bytes(8)), (0x27, bytes([1]) + bytes(7)), (0x4E, bytes(8)), (0x47, bytes([1]) + bytes(7))]
        assert setup.drives.states() == IDLE and setup.drives.applied_torque_nm().tolist() == [0.0, 0.0]
        with pytest.raises(SafeStop, match="stopped"):
            setup.master.read()


def test_what_the_odrive_master_refuses(odrive):
    bus = LockstepBus("odrive-refusals")
    try:
        with pytest.raises(PeriodError, match="timing.period_us is 1000, the scenario's period is 2000 us"):
            OdriveMaster(bus, odrive, 2e-3)
        with pytest.raises(ValueError, match="actuation must be 'immediate'"):
            OdriveMaster(bus, odrive, 1e-3, actuation="next_period")
        with pytest.raises(ValueError, match="carries no time"):
            OdriveMaster(bus, odrive, 1e-3).start(1.0)
    finally:
        bus.shutdown()
