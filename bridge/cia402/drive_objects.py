"""The virtual drives' object dictionary: values read over SDO come from the process data
(statusword, torque, position, velocity as last sampled), writes are checked before canopen stores
them (mode 10 only, max torque in range, a controlword the state machine accepts), and enabling
operation is refused while the drive cannot produce torque.

A part of VirtualDrives (bridge.cia402.drive): its state is the drives'."""

from __future__ import annotations

import logging
import struct

import canopen
from canopen.sdo import SdoAbortedError

from bridge.cia402 import profile as cia402
from bridge.cia402.profile import State

log = logging.getLogger("bridge.cia402.drive")

ABORT_DEVICE_STATE = 0x08000022  # data cannot be transferred because of the present device state
ABORT_VALUE_RANGE = 0x06090030
EMCY_SOFTWARE = 0x6100  # "internal software": the plant FMU failed


class DriveObjects:
    # --- object dictionary -------------------------------------------------------------------------
    @staticmethod
    def _od_value(node: canopen.LocalNode, index: int, subindex: int = 0):
        od = node.object_dictionary[index]
        if not isinstance(od, canopen.objectdictionary.ODVariable):
            od = od[subindex]
        return od.decode_raw(node.get_data(index, subindex))

    def _on_sdo_read(self, j: int, index: int):
        jt = self.joints[j]
        if index == cia402.STATUSWORD:
            return jt.machine.statusword(jt.limited)
        if index == cia402.MODES_OF_OPERATION_DISPLAY:
            return self._od_value(jt.node, cia402.MODES_OF_OPERATION)
        if index == cia402.TORQUE_ACTUAL:
            return self._applied[j]
        if index in (cia402.POSITION_ACTUAL, cia402.VELOCITY_ACTUAL):  # as last sampled
            return self._wire_state[index == cia402.VELOCITY_ACTUAL][j]
        return None

    def _on_sdo_write(self, j: int, index: int, data: bytes) -> None:
        """Checks before canopen stores the value; an SdoAbortedError becomes the SDO abort."""
        jt = self.joints[j]
        if index == cia402.MODES_OF_OPERATION:
            if struct.unpack("<b", data)[0] != cia402.MODE_CST:
                raise SdoAbortedError(ABORT_VALUE_RANGE)  # this drive has CST only
        elif index == cia402.MAX_TORQUE:
            value = struct.unpack("<H", data)[0]
            if not 1 <= value <= 32767:
                raise SdoAbortedError(ABORT_VALUE_RANGE)
            self._max_torque[j] = value
        elif index == cia402.CONTROLWORD:
            problem = self._apply_controlword(jt, struct.unpack("<H", data)[0])
            if problem:
                raise SdoAbortedError(ABORT_DEVICE_STATE)

    def _apply_controlword(self, jt, cw: int) -> str | None:
        """Run the state machine on a controlword (SDO or RPDO); why enabling is refused, if it is."""
        machine = jt.machine
        if machine.state is State.OPERATION_ENABLED and cia402.is_enable_operation(cw):
            machine.on_controlword(cw)  # the cyclic case: no transition
            return None
        if cia402.is_enable_operation(cw) and jt.machine.state in (State.SWITCHED_ON, State.READY_TO_SWITCH_ON):
            problem = self._enable_problem(jt)
            if problem:
                log.warning("node %d refuses to enable operation: %s", jt.node.id, problem)
                return problem
        was_enabled = jt.machine.torque_enabled
        jt.machine.on_controlword(cw)
        if not jt.machine.torque_enabled:
            self._zero(jt)
        if jt.machine.torque_enabled != was_enabled:
            self._arm_sync_watchdog()
        return None

    def _enable_problem(self, jt) -> str | None:
        if jt.node.nmt.state != "OPERATIONAL":
            return "NMT state is not OPERATIONAL"
        if self._od_value(jt.node, cia402.MODES_OF_OPERATION) != cia402.MODE_CST:
            return "modes of operation 0x6060 is not 10 (CST)"
        if not self._od_value(jt.node, cia402.CYCLE_PERIOD):
            return "communication cycle period 0x1006 is 0"
        if jt.rpdo is None:
            return "no RPDO maps controlword 0x6040 and target torque 0x6071"
        if not self._running:
            return "the simulation is not running (the plant FMU could not be reset)"
        return None
