"""The ODrive master's start-up judges the axes on heartbeats within the start-up time-out, however
late the drive takes the closed-loop command: a drive that is slow to take it (a loaded machine:
QEMU TCG stalled the drive process for over 1 s) is not refused for the IDLE heartbeats it sends
meanwhile; one that stays IDLE past the time-out is refused in one line."""

from __future__ import annotations

import time

import can
import pytest

from bridge.inprocess import InProcessBus
from bridge.odrive import cansimple as cs
from bridge.protocols import DriveSetupError

CLOSED = [cs.AXIS_STATE_CLOSED_LOOP_CONTROL] * 2
HOLD_S = 1.5  # longer than the 1 s after which the master used to judge the heartbeats


class SlowToTakeClosedLoop:
    """The drives' bus: a Set_Axis_State frame reaches the drives HOLD_S after it came, everything
    else at once; heartbeats go on meanwhile (the drives poll this bus)."""

    def __init__(self, bus: can.BusABC):
        self._bus = bus
        self._held: list[tuple[float, can.Message]] = []
        self.held = 0

    def recv(self, timeout=None):
        now = time.monotonic()
        if self._held and self._held[0][0] <= now:
            return self._held.pop(0)[1]
        if self._held:
            timeout = min(timeout, self._held[0][0] - now) if timeout is not None else self._held[0][0] - now
        msg = self._bus.recv(timeout)
        if msg is not None and msg.arbitration_id & 0x1F == cs.SET_AXIS_STATE and not msg.is_remote_frame:
            self._held.append((time.monotonic() + HOLD_S, msg))
            self.held += 1
            return None
        return msg

    def __getattr__(self, name):
        return getattr(self._bus, name)


def test_a_drive_slow_to_take_the_closed_loop_command_starts(paper, odrive):
    with InProcessBus(paper, odrive, synchronous=False, wrap_drive_bus=SlowToTakeClosedLoop) as setup:
        started = time.monotonic()
        setup.master.start(0.0)
        elapsed = time.monotonic() - started
        assert setup.drive_bus.held == 2 and elapsed >= HOLD_S  # IDLE heartbeats for HOLD_S after the command
        assert setup.drives.states() == CLOSED
        sample = setup.master.read()
        assert sample.t == 0.0
        setup.master.close()


def test_a_drive_slower_than_the_startup_timeout_is_refused_in_one_line(paper, odrive):
    with InProcessBus(paper, odrive, synchronous=False, wrap_drive_bus=SlowToTakeClosedLoop) as setup:
        setup.master.startup_timeout_s = 1.0
        with pytest.raises(DriveSetupError, match=r"joint 'shoulder' \(node 1\) did not report CLOSED_LOOP_CONTROL "
                                                  r"without error within 1 s on .* \(heartbeat: IDLE, axis error NONE\)"):
            setup.master.start(0.0)
