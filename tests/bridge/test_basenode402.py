"""python canopen's BaseNode402 (a CiA 402 master the project did not write) drives the virtual
drive: PDO maps read over SDO, mode CST, OPERATION ENABLED, cyclic RPDO with a target torque,
SYNC lost -> fault (EMCY 0x8100), reset_from_fault -> enabled again (error-reset EMCY, 0x1001
cleared); in lockstep (bridge.lockstep bus) and in real time (`virtual`, the drives' thread)."""

from __future__ import annotations

import time

import pytest
from canopen.profiles.p402 import BaseNode402

from bridge.cia402 import profile as cia402
from bridge.cia402.profile import State
from tests.bridge.conftest import with_timing
from tests.bridge.drive_rig import DriveRig

PERIOD_S = 0.01
TARGET_PERMILLE = 300


def wait_for(condition, timeout_s: float = 3.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_basenode402_runs_faults_on_sync_loss_and_resets(paper, config, mode):
    timing = with_timing(config, lockstep_sync_timeout_ms=300, sync_missing_periods=30)
    with DriveRig(paper.with_duration(1.0), timing, mode=mode) as rig:
        node = rig.remote(0, BaseNode402)
        node.TIMEOUT_SWITCH_STATE_FINAL = node.TIMEOUT_SWITCH_STATE_SINGLE = 3.0  # a loaded machine
        node.nmt.state = "PRE-OPERATIONAL"
        node.setup_402_state_machine()  # the drive's PDO maps, read over SDO
        node.sdo[cia402.CYCLE_PERIOD].raw = round(PERIOD_S * 1e6)
        node.op_mode = "CYCLIC SYNCHRONOUS TORQUE"
        op_mode = node.op_mode
        node.nmt.state = "OPERATIONAL"
        rig.network.sync.start(PERIOD_S)
        node.rpdo[1].start(PERIOD_S)  # transmission type 1: sent every period, taken at the SYNC
        node.state = "OPERATION ENABLED"
        node.rpdo_pointers[cia402.TARGET_TORQUE].raw = TARGET_PERMILLE
        assert wait_for(lambda: node.tpdo_values[cia402.TORQUE_ACTUAL] == TARGET_PERMILLE)
        enabled_statusword = node.check_statusword()
        start = node.tpdo_values[cia402.POSITION_ACTUAL]
        assert wait_for(lambda: node.tpdo_values[cia402.POSITION_ACTUAL] != start)

        rig.network.sync.stop()  # SYNC lost: the drive faults, its EMCY tells the master
        emcy = node.emcy.wait(cia402.EMCY_COMMUNICATION, timeout=3.0)
        with rig.lock:
            state_without_sync, torque_without_sync = rig.drives.states()[0], rig.drives.applied_torque_nm()[0]
        register_in_fault = node.sdo[0x1001].raw
        rig.network.sync.start(PERIOD_S)
        assert wait_for(lambda: node.state == "FAULT")

        node.reset_from_fault()
        state_after_reset = node.state
        register_after_reset = node.sdo[0x1001].raw
        reset_emcy = [e.code for e in node.emcy.log]
        assert wait_for(lambda: node.tpdo_values[cia402.TORQUE_ACTUAL] == TARGET_PERMILLE)
        node.rpdo[1].stop()
        with rig.lock:
            faults = [(f.joint, f.code) for f in rig.drives.report.faults]
    assert op_mode == "CYCLIC SYNCHRONOUS TORQUE"
    assert enabled_statusword & 0x6F == 0x27 and enabled_statusword & cia402.SW_FOLLOWS_TARGET
    assert emcy is not None and emcy.register == cia402.ERROR_REGISTER_COMMUNICATION
    assert state_without_sync is State.FAULT and torque_without_sync == 0.0
    assert register_in_fault == cia402.ERROR_REGISTER_COMMUNICATION
    assert state_after_reset == "OPERATION ENABLED" and register_after_reset == 0
    assert reset_emcy == [cia402.EMCY_COMMUNICATION, cia402.EMCY_ERROR_RESET]
    assert faults == [(0, cia402.EMCY_COMMUNICATION)]
