"""The master's start-up: each drive answering SDO and being a CiA 402 drive with CST, its
configuration over SDO (mode 10, cycle period 0x1006, max torque, PDO maps with canopen, heartbeat
producer), and the enable sequence (with a fault reset first if the drive is in fault). Errors
are DriveSetupErrors naming the joint, its node and the problem.

A part of Cia402Master (bridge.cia402.master): its state is the master's."""

from __future__ import annotations

import time

import canopen
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from bridge.cia402.pdo import map_pdos
from bridge.cia402 import profile as cia402
from bridge.cia402.profile import State, state_from_statusword
from bridge.protocols import DriveSetupError


class Cia402Startup:
    def _who(self, j: int) -> str:
        return f"joint {self.config.joints[j].name!r} (node {self.nodes[j].id})"

    def _wait_for_drive(self, j: int, node: canopen.RemoteNode, deadline: float) -> None:
        """The drive answers SDO (it may still be booting, or its process starting): retried until deadline."""
        saved, node.sdo.RESPONSE_TIMEOUT = node.sdo.RESPONSE_TIMEOUT, 0.2
        try:
            while True:
                try:
                    device_type = node.sdo[0x1000].raw
                    break
                except SdoCommunicationError:
                    if time.monotonic() > deadline:
                        raise DriveSetupError(f"{self._who(j)} does not answer SDO on {self.bus_name} "
                                              f"within {self.startup_timeout_s:g} s: is the drive there?") from None
        finally:
            node.sdo.RESPONSE_TIMEOUT = saved
        if device_type & 0xFFFF != 402:
            raise DriveSetupError(f"{self._who(j)} is not a CiA 402 drive (device type 0x{device_type:08X})")
        if cia402.SUPPORTED_DRIVE_MODES in node.object_dictionary:
            if not node.sdo[cia402.SUPPORTED_DRIVE_MODES].raw & cia402.SUPPORTED_CST:
                raise DriveSetupError(f"{self._who(j)} does not support cyclic synchronous torque (0x6502 bit 9)")

    def _configure(self, j: int, node: canopen.RemoteNode, t0: float) -> None:
        joint, sdo = self.config.joints[j], node.sdo
        rated = sdo[cia402.RATED_TORQUE].raw
        if rated != joint.rated_torque_mnm:
            raise DriveSetupError(f"{self._who(j)}: the drive's rated torque 0x6076 is {rated} mN m, the drive "
                                  f"configuration {self.config.path} says {joint.rated_torque_mnm} mN m")
        sdo[cia402.MODES_OF_OPERATION].raw = cia402.MODE_CST
        if sdo[cia402.MODES_OF_OPERATION_DISPLAY].raw != cia402.MODE_CST:
            raise DriveSetupError(f"{self._who(j)} did not take mode 10 (CST)")
        sdo[cia402.CYCLE_PERIOD].raw = self.cycle_us
        sdo[cia402.MAX_TORQUE].raw = int(self.codec.max_torque_permille[j])
        if cia402.SIMULATION_START_TIME in node.object_dictionary:
            sdo[cia402.SIMULATION_START_TIME].raw = float(t0)
        for pdo_map in map_pdos(node, self.actuation):
            pdo_map.save()  # canopen: the communication and mapping records over SDO
        sdo[cia402.HEARTBEAT_PRODUCER].raw = self.config.timing.heartbeat_producer_ms

    def _enable(self, j: int, node: canopen.RemoteNode) -> None:
        """The CiA 402 enable sequence over SDO, with a fault reset first if the drive is in fault."""
        sdo = node.sdo
        state = state_from_statusword(sdo[cia402.STATUSWORD].raw)
        steps = [(cia402.CW_SHUTDOWN, State.READY_TO_SWITCH_ON), (cia402.CW_SWITCH_ON, State.SWITCHED_ON),
                 (cia402.CW_ENABLE_OPERATION, State.OPERATION_ENABLED)]
        if state in (State.FAULT, State.FAULT_REACTION_ACTIVE):
            sdo[cia402.CONTROLWORD].raw = 0  # bit 7 must rise
            steps.insert(0, (cia402.CW_FAULT_RESET, State.SWITCH_ON_DISABLED))
        for controlword, expected in steps:
            try:
                sdo[cia402.CONTROLWORD].raw = controlword
            except SdoAbortedError as error:
                raise DriveSetupError(f"{self._who(j)} refused controlword 0x{controlword:02X}: {error}") from None
            statusword = sdo[cia402.STATUSWORD].raw
            state = state_from_statusword(statusword)
            if state is not expected:
                raise DriveSetupError(f"{self._who(j)}: controlword 0x{controlword:02X} should lead to "
                                      f"{expected.value!r}, the drive is in {state.value!r} "
                                      f"(statusword 0x{statusword:04X})")
