"""Real time: the virtual drive's RPDO watchdog is judged once what waits in its receive queue is
read. After a stall of the drive's process a SYNC can be handled with the RPDO right behind it in
the queue: that is no missed RPDO; with none behind it the drive faults as before (EMCY 0x8250)."""

from __future__ import annotations

import time

import pytest

from bridge.cia402 import profile as cia402
from bridge.cia402.profile import State
from tests.bridge.conftest import with_timing
from tests.bridge.drive_rig import DriveRig
from tests.bridge.test_drive_interop import CYCLE_US, configure, enable, rpdo

LIMIT = 20  # rpdo_missing_periods: 200 ms at the rig's 10 ms period


@pytest.mark.parametrize("rpdo_behind, faults", [(True, []), (False, [(0, cia402.EMCY_RPDO_TIMEOUT)])])
def test_a_stalled_drive_judges_its_rpdo_watchdog_after_reading_its_queue(paper, config, rpdo_behind, faults):
    timing = with_timing(config, rpdo_missing_periods=LIMIT, sync_missing_periods=1000)
    with DriveRig(paper.with_duration(1.0), timing, mode="realtime") as rig:
        node = rig.remote(0)
        configure([node])
        node.nmt.state = "OPERATIONAL"
        enable(node)
        for _ in range(5):  # enabled, RPDO and SYNC every period
            rpdo(rig, 1, target=100)
            rig.sync()
            time.sleep(CYCLE_US / 1e6)
        rig.thread.stop()  # the drives' process stalls ...
        time.sleep((LIMIT + 3) * CYCLE_US / 1e6)  # ... for 23 periods (and the last one's)
        rig.sync()  # the master's next SYNC and, for rpdo_behind, its RPDO wait in the drives' queue
        if rpdo_behind:
            rpdo(rig, 1, target=100)
        time.sleep(0.01)
        for _ in range(5):  # the drives read their queue empty, and once more
            rig.drives.poll(0.0)
        states, got = rig.drives.states(), [(f.joint, f.code) for f in rig.drives.report.faults]
    assert got == faults
    assert states[0] is (State.OPERATION_ENABLED if rpdo_behind else State.FAULT)
    if not rpdo_behind:  # judged after the queue was read, not at once (that is for twice the limit)
        missed = int(rig.drives.report.faults[0].text.removeprefix("no RPDO for ").split()[0])
        assert LIMIT <= missed < 2 * LIMIT
