"""The master's start-up: each drive answering SDO and being a CiA 402 drive with CST, its
configuration over SDO (mode 10, cycle period 0x1006, max torque, PDO maps with canopen, heartbeat
producer), and the enable sequence (with a fault reset first if the drive is in fault). Errors
are DriveSetupErrors naming the joint, its node and the problem.

A part of Cia402Master (bridge.cia402.master): its state is the master's."""

from __future__ import annotations

import contextlib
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

    @contextlib.contextmanager
    def _sdo_step(self, j: int, what: str):
        """An SDO exchange of the set-up: the drive's abort or silence is a DriveSetupError naming the
        joint, its node and what was asked (the abort code says why)."""
        try:
            yield
        except SdoAbortedError as error:
            raise DriveSetupError(f"{self._who(j)} refused {what}: {error}") from None
        except SdoCommunicationError as error:
            raise DriveSetupError(f"{self._who(j)} did not answer {what}: {error}") from None

    def _read(self, j: int, node: canopen.RemoteNode, index: int, name: str) -> int:
        with self._sdo_step(j, f"reading 0x{index:04X} ({name})"):
            return node.sdo[index].raw

    def _write(self, j: int, node: canopen.RemoteNode, index: int, name: str, value) -> None:
        with self._sdo_step(j, f"writing 0x{index:04X} ({name}) = {value}"):
            node.sdo[index].raw = value

    def _wait_for_drive(self, j: int, node: canopen.RemoteNode, deadline: float) -> None:
        """The drive answers SDO (it may still be booting, or its process starting): retried until deadline."""
        saved, node.sdo.RESPONSE_TIMEOUT = node.sdo.RESPONSE_TIMEOUT, 0.2
        try:
            while True:
                try:
                    device_type = node.sdo[0x1000].raw
                    break
                except SdoAbortedError as error:
                    raise DriveSetupError(f"{self._who(j)} refused reading 0x1000 (device type): {error}") from None
                except SdoCommunicationError:
                    if time.monotonic() > deadline:
                        raise DriveSetupError(f"{self._who(j)} does not answer SDO on {self.bus_name} "
                                              f"within {self.startup_timeout_s:g} s: is the drive there?") from None
        finally:
            node.sdo.RESPONSE_TIMEOUT = saved
        if device_type & 0xFFFF != 402:
            raise DriveSetupError(f"{self._who(j)} is not a CiA 402 drive (device type 0x{device_type:08X})")
        if cia402.SUPPORTED_DRIVE_MODES in node.object_dictionary:
            if not self._read(j, node, cia402.SUPPORTED_DRIVE_MODES, "supported drive modes") & cia402.SUPPORTED_CST:
                raise DriveSetupError(f"{self._who(j)} does not support cyclic synchronous torque (0x6502 bit 9)")

    def _configure(self, j: int, node: canopen.RemoteNode, t0: float) -> None:
        joint = self.config.joints[j]
        rated = self._read(j, node, cia402.RATED_TORQUE, "rated torque")
        if rated != joint.rated_torque_mnm:
            raise DriveSetupError(f"{self._who(j)}: the drive's rated torque 0x6076 is {rated} mN m, the drive "
                                  f"configuration {self.config.path} says {joint.rated_torque_mnm} mN m")
        self._write(j, node, cia402.MODES_OF_OPERATION, "modes of operation", cia402.MODE_CST)
        if self._read(j, node, cia402.MODES_OF_OPERATION_DISPLAY, "modes of operation display") != cia402.MODE_CST:
            raise DriveSetupError(f"{self._who(j)} did not take mode 10 (CST)")
        self._write(j, node, cia402.CYCLE_PERIOD, "communication cycle period, us", self.cycle_us)
        self._write(j, node, cia402.MAX_TORQUE, "max torque, per mille", int(self.codec.max_torque_permille[j]))
        if cia402.SIMULATION_START_TIME in node.object_dictionary:
            self._write(j, node, cia402.SIMULATION_START_TIME, "simulation start time, s", float(t0))
        for pdo_map in map_pdos(node, self.actuation, self.config.pdo):
            with self._sdo_step(j, f"the mapping of {pdo_map.name}"):
                pdo_map.save()  # canopen: the communication and mapping records over SDO
        self._write(j, node, cia402.HEARTBEAT_PRODUCER, "producer heartbeat time, ms",
                    self.config.timing.heartbeat_producer_ms)

    def _enable(self, j: int, node: canopen.RemoteNode) -> None:
        """The CiA 402 enable sequence over SDO, with a fault reset first if the drive is in fault."""
        state = state_from_statusword(self._read(j, node, cia402.STATUSWORD, "statusword"))
        steps = [(cia402.CW_SHUTDOWN, State.READY_TO_SWITCH_ON), (cia402.CW_SWITCH_ON, State.SWITCHED_ON),
                 (cia402.CW_ENABLE_OPERATION, State.OPERATION_ENABLED)]
        if state in (State.FAULT, State.FAULT_REACTION_ACTIVE):
            self._write(j, node, cia402.CONTROLWORD, "controlword", 0)  # bit 7 must rise
            steps.insert(0, (cia402.CW_FAULT_RESET, State.SWITCH_ON_DISABLED))
        for controlword, expected in steps:
            with self._sdo_step(j, f"controlword 0x{controlword:02X}"):
                node.sdo[cia402.CONTROLWORD].raw = controlword
            statusword = self._read(j, node, cia402.STATUSWORD, "statusword")
            state = state_from_statusword(statusword)
            if state is not expected:
                raise DriveSetupError(f"{self._who(j)}: controlword 0x{controlword:02X} should lead to "
                                      f"{expected.value!r}, the drive is in {state.value!r} "
                                      f"(statusword 0x{statusword:04X})")
        self._enabled_statusword[j] = statusword  # the newest until an event-driven status TPDO comes
