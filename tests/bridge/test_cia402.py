"""The CiA 402 drive state machine and statusword, against the transitions of CiA 402 part 2."""

from __future__ import annotations

import pytest

from bridge.cia402.profile import DriveStateMachine, State, state_from_statusword

S = State
SHUTDOWN, SWITCH_ON, ENABLE, DISABLE_VOLTAGE, QUICK_STOP, DISABLE_OPERATION = 0x06, 0x07, 0x0F, 0x00, 0x02, 0x07

# (from, controlword, to): the device control commands of CiA 402-2, transitions 2-12 and 16
TRANSITIONS = [
    (S.SWITCH_ON_DISABLED, SHUTDOWN, S.READY_TO_SWITCH_ON),  # 2
    (S.SWITCH_ON_DISABLED, ENABLE, S.SWITCH_ON_DISABLED),  # no such transition
    (S.READY_TO_SWITCH_ON, SWITCH_ON, S.SWITCHED_ON),  # 3
    (S.READY_TO_SWITCH_ON, ENABLE, S.OPERATION_ENABLED),  # 3 + 4
    (S.READY_TO_SWITCH_ON, DISABLE_VOLTAGE, S.SWITCH_ON_DISABLED),  # 7
    (S.READY_TO_SWITCH_ON, QUICK_STOP, S.SWITCH_ON_DISABLED),  # 7
    (S.SWITCHED_ON, ENABLE, S.OPERATION_ENABLED),  # 4
    (S.SWITCHED_ON, SHUTDOWN, S.READY_TO_SWITCH_ON),  # 6
    (S.SWITCHED_ON, DISABLE_VOLTAGE, S.SWITCH_ON_DISABLED),  # 10
    (S.OPERATION_ENABLED, DISABLE_OPERATION, S.SWITCHED_ON),  # 5
    (S.OPERATION_ENABLED, SHUTDOWN, S.READY_TO_SWITCH_ON),  # 8
    (S.OPERATION_ENABLED, DISABLE_VOLTAGE, S.SWITCH_ON_DISABLED),  # 9
    (S.OPERATION_ENABLED, QUICK_STOP, S.QUICK_STOP_ACTIVE),  # 11
    (S.OPERATION_ENABLED, ENABLE, S.OPERATION_ENABLED),
    (S.QUICK_STOP_ACTIVE, DISABLE_VOLTAGE, S.SWITCH_ON_DISABLED),  # 12
    (S.QUICK_STOP_ACTIVE, ENABLE, S.OPERATION_ENABLED),  # 16
    (S.FAULT, ENABLE, S.FAULT),
    (S.FAULT, SHUTDOWN, S.FAULT),
]


@pytest.mark.parametrize("start, controlword, end", TRANSITIONS)
def test_transition(start, controlword, end):
    machine = DriveStateMachine()
    machine.state = start
    machine.on_controlword(controlword)
    assert machine.state is end
    assert machine.torque_enabled == (end is S.OPERATION_ENABLED)


def test_fault_reset_needs_a_rising_edge_of_bit_7():
    machine = DriveStateMachine()
    machine.on_controlword(0x80)  # bit 7 high before the fault
    machine.fault(0x8250)
    machine.on_controlword(0x80)  # still high: no edge
    assert machine.state is S.FAULT and machine.fault_code == 0x8250
    machine.on_controlword(0x00)
    machine.on_controlword(0x80)
    assert machine.state is S.SWITCH_ON_DISABLED and machine.fault_code == 0


def test_enable_sequence():
    machine = DriveStateMachine()
    for controlword, state in ((SHUTDOWN, S.READY_TO_SWITCH_ON), (SWITCH_ON, S.SWITCHED_ON),
                               (ENABLE, S.OPERATION_ENABLED)):
        machine.on_controlword(controlword)
        assert machine.state is state


# the statusword patterns of CiA 402-2 (bits 0-3, 5, 6), with "remote" (bit 9) and, where the
# power stage is on, "voltage enabled" (bit 4)
STATUSWORDS = {S.SWITCH_ON_DISABLED: 0x0240, S.READY_TO_SWITCH_ON: 0x0231, S.SWITCHED_ON: 0x0233,
               S.OPERATION_ENABLED: 0x0237, S.QUICK_STOP_ACTIVE: 0x0217, S.FAULT: 0x0208}


@pytest.mark.parametrize("state, statusword", STATUSWORDS.items())
def test_statusword(state, statusword):
    machine = DriveStateMachine()
    machine.state = state
    assert machine.statusword() == statusword
    assert machine.statusword(internal_limit=True) == statusword | 0x0800
    assert state_from_statusword(statusword) is state


def test_unknown_statusword():
    assert state_from_statusword(0x0001) is S.UNKNOWN


@pytest.mark.parametrize("state", list(STATUSWORDS))
def test_cst_bit_12_only_while_operation_is_enabled(state):
    """CiA 402 CST: bit 12 "drive follows the command value" (1: the target torque is used)."""
    machine = DriveStateMachine()
    machine.state = state
    following = machine.statusword(follows_target=True)
    assert following & 0x1000 == (0x1000 if state is S.OPERATION_ENABLED else 0)
    assert following & ~0x1000 == machine.statusword() == STATUSWORDS[state]
