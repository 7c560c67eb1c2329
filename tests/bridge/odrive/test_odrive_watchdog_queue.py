"""The axis watchdog is judged with the drive's receive queue drained: a stall of the drive's process
is not blamed on a master whose frames wait in the queue; a master that went silent still trips it."""

from __future__ import annotations

import time

import can

from bridge.inprocess import InProcessBus
from bridge.odrive import cansimple as cs
from tests.bridge.odrive.conftest import with_timing
from tests.bridge.odrive.test_odrive_faults import CLOSED, TORQUE_IDS, periods

WATCHDOG_MS = 100


def test_a_stalled_drive_reads_the_queued_frames_before_it_judges_the_watchdog(paper, odrive):
    config = with_timing(odrive, watchdog_timeout_ms=WATCHDOG_MS)
    with InProcessBus(paper, config, synchronous=False) as setup:
        master, drives = setup.master, setup.drives
        master.start(0.0)
        periods(master, 5)
        assert drives.states() == CLOSED
        setup.drive_thread.stop()  # the drive's process stalls from here; this test polls for it
        peer = setup.open_peer()
        try:
            # the master goes on commanding both axes for 3 watchdog times while the drive does not read
            stalled = time.monotonic()
            while time.monotonic() - stalled < 3 * WATCHDOG_MS / 1e3:
                for cob in sorted(TORQUE_IDS):
                    peer.send(can.Message(arbitration_id=cob, data=bytes(8), is_extended_id=False))
                time.sleep(0.01)
            drives.poll(0.0)  # the stall ends: every queued frame fed its axis before the judgement
            assert drives.states() == CLOSED and drives.report.faults == []
            time.sleep(3 * WATCHDOG_MS / 1e3)  # now the master is silent for real
            drives.poll(0.0)
        finally:
            peer.shutdown()
        assert drives.errors() == [cs.ERROR_WATCHDOG_TIMER_EXPIRED] * 2
        assert [f.error for f in drives.report.faults] == [cs.ERROR_WATCHDOG_TIMER_EXPIRED] * 2
