"""The virtual drives' object dictionary: values read over SDO come from the process data
(statusword, torque, position, velocity as last sampled), writes are checked before canopen stores
them, and enabling operation is refused while the drive cannot produce torque.

Writes, as a real drive takes them (an SdoAbortedError becomes the SDO abort):
- 0x6060 modes of operation: 10 (CST) only.
- 0x6072 max torque: 1 .. the drive file's max_torque_permille (the drive's peak torque; above it
  abort 0x06090031, value too high). While torque may be produced (OPERATION ENABLED, QUICK STOP
  ACTIVE) it may be lowered, taking effect at once, but not raised (abort 0x08000022, device
  state): a write must not lift the limit a run was enabled with.
- 0x1006 communication cycle period: any time, as long as it changes no enabled drive's period
  (else abort 0x08000022); with no drive enabled it sets the simulation's period from the present
  sampling instant on. 0 = no period: time stands still and the drive refuses to enable.
- 0x6040 controlword: the state machine; refused enabling is abort 0x08000022. Enabling without a
  usable cycle period (0x1006 = 0, or not the simulation's) faults the drive with EMCY 0x6320.
Any other exception in a callback faults all drives (EMCY 0x6100) and aborts with 0x08000000.

A part of VirtualDrives (bridge.cia402.drive): its state is the drives'."""

from __future__ import annotations

import logging
import struct

import canopen
from canopen.sdo import SdoAbortedError

from bridge.cia402 import profile as cia402
from bridge.cia402.profile import State

log = logging.getLogger("bridge.cia402.drive")

ABORT_GENERAL = 0x08000000
ABORT_DEVICE_STATE = 0x08000022  # data cannot be transferred because of the present device state
ABORT_VALUE_RANGE = 0x06090030
ABORT_VALUE_TOO_HIGH = 0x06090031
_TORQUE_MAY_ACT = (State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE)


class DriveObjects:
    @staticmethod
    def _od_value(node: canopen.LocalNode, index: int, subindex: int = 0):
        od = node.object_dictionary[index]
        if not isinstance(od, canopen.objectdictionary.ODVariable):
            od = od[subindex]
        return od.decode_raw(node.get_data(index, subindex))

    def _on_sdo_read(self, j: int, index: int):
        jt = self.joints[j]
        if index == cia402.STATUSWORD:
            return self._statusword(jt)
        if index == cia402.MODES_OF_OPERATION_DISPLAY:
            return self._od_value(jt.node, cia402.MODES_OF_OPERATION)
        if index == cia402.TORQUE_ACTUAL:
            return self._applied[j]
        if index in (cia402.POSITION_ACTUAL, cia402.VELOCITY_ACTUAL):  # as last sampled
            return self._wire_state[index == cia402.VELOCITY_ACTUAL][j]
        return None

    def _on_sdo_write(self, j: int, index: int, data: bytes) -> None:
        """Checks before canopen stores the value; an SdoAbortedError becomes the SDO abort."""
        try:
            self._check_write(self.joints[j], index, data)
        except SdoAbortedError:
            raise
        except Exception as error:  # the drive's own bug: never a drive that runs on regardless
            self._internal_error(f"SDO write of 0x{index:04X} = {bytes(data).hex()}", error)
            raise SdoAbortedError(ABORT_GENERAL) from None

    def _check_write(self, jt, index: int, data: bytes) -> None:
        if index == cia402.MODES_OF_OPERATION:
            if struct.unpack("<b", data)[0] != cia402.MODE_CST:
                raise SdoAbortedError(ABORT_VALUE_RANGE)  # this drive has CST only
        elif index == cia402.MAX_TORQUE:
            value = struct.unpack("<H", data)[0]
            if value < 1:
                raise SdoAbortedError(ABORT_VALUE_RANGE)
            if value > self.config.joints[jt.index].max_torque_permille:
                raise SdoAbortedError(ABORT_VALUE_TOO_HIGH)
            if jt.machine.state in _TORQUE_MAY_ACT and value > self._max_torque[jt.index]:
                log.warning("node %d refuses to raise max torque 0x6072 from %d to %d while torque may act",
                            jt.node.id, self._max_torque[jt.index], value)
                raise SdoAbortedError(ABORT_DEVICE_STATE)
            self._max_torque[jt.index] = value
        elif index == cia402.CYCLE_PERIOD:
            self._write_cycle_period(jt, struct.unpack("<L", data)[0])
        elif index == cia402.CONTROLWORD:
            if self._apply_controlword(jt, struct.unpack("<H", data)[0]):
                raise SdoAbortedError(ABORT_DEVICE_STATE)

    def _write_cycle_period(self, jt, cycle_us: int) -> None:
        if cycle_us == self._od_value(jt.node, cia402.CYCLE_PERIOD):
            return
        if cycle_us != self._cycle_us and any(other.machine.torque_enabled for other in self.joints):
            log.warning("node %d refuses 0x1006 = %d us: the simulation runs at %d us with a drive enabled",
                        jt.node.id, cycle_us, self._cycle_us)
            raise SdoAbortedError(ABORT_DEVICE_STATE)
        if self._running:  # the sampling instant last served stays; the next ones are cycle_us apart
            self._set_period(self._t_at(max(self._k, 0)), cycle_us)
            self._arm_sync_watchdog()

    def _apply_controlword(self, jt, cw: int) -> str | None:
        """Run the state machine on a controlword (SDO or RPDO); why enabling is refused, if it is."""
        machine = jt.machine
        if machine.state is State.OPERATION_ENABLED and cia402.is_enable_operation(cw):
            machine.on_controlword(cw)  # the cyclic case: no transition
            return None
        if cia402.is_enable_operation(cw) and machine.state in (State.SWITCHED_ON, State.READY_TO_SWITCH_ON,
                                                                 State.QUICK_STOP_ACTIVE):
            problem = self._enable_problem(jt)
            if problem:
                log.warning("node %d refuses to enable operation: %s", jt.node.id, problem)
                if problem.startswith(_PERIOD_PROBLEM):
                    self._fault(jt, cia402.EMCY_PARAMETER, problem)
                return problem
        was_enabled, was_fault = machine.torque_enabled, machine.state is State.FAULT
        machine.on_controlword(cw)
        if not machine.torque_enabled:
            self._zero(jt)
        if machine.torque_enabled != was_enabled:
            self._arm_sync_watchdog()
        if was_fault and machine.state is not State.FAULT:
            self._fault_reset(jt)
        self._state_changed(jt)
        return None

    def _enable_problem(self, jt) -> str | None:
        if jt.node.nmt.state != "OPERATIONAL":
            return "NMT state is not OPERATIONAL"
        if self._od_value(jt.node, cia402.MODES_OF_OPERATION) != cia402.MODE_CST:
            return "modes of operation 0x6060 is not 10 (CST)"
        if not self._running:
            return "the simulation is not running (the plant FMU could not be reset)"
        if self._plant_failed is not None:
            return f"the plant FMU failed: {self._plant_failed}"
        cycle_us = self._od_value(jt.node, cia402.CYCLE_PERIOD)
        if not cycle_us:
            return f"{_PERIOD_PROBLEM} 0x1006 is 0: no period to run at"
        if cycle_us != self._cycle_us:
            return f"{_PERIOD_PROBLEM} 0x1006 is {cycle_us} us, the simulation runs at {self._cycle_us} us"
        if jt.rpdo is None:
            return "no RPDO maps controlword 0x6040 and target torque 0x6071"
        return None


_PERIOD_PROBLEM = "communication cycle period"
