"""Plant side: the virtual CiA 402 drives of all joints (one canopen LocalNode each) around ONE plant FMU.

Time is the SYNC's (the cycle in drive_cycle): in lockstep the SYNC paces simulated time as fast as
the master sends it; in real time the master's periodic SYNC paces it, so the FMU advances in real
time. Each node follows its own NMT state (drive_nmt); the SDO side of the object dictionary, with
the checks of what a master may write when, is drive_objects.

canopen does NMT, SDO (server), the heartbeat producer, EMCY and reads the PDO maps the master
configured; the PDO frames are packed with bridge.cia402.pdo layouts from those maps (event-driven
TPDOs, with their inhibit time and event timer: drive_events). Frames are
read by poll() in the caller's thread (the main thread of `sofntsm drive`, a thread of bridge.inprocess),
or handed to handle() by a synchronous bus (bridge.lockstep): no Notifier thread in between. Every
frame handle() is given is counted once in the DriveReport (drive_report): taken, or ignored by why.

Safety: a drive produces torque only in OPERATION ENABLED. The watchdog faults it (statusword
fault bit, EMCY, zero torque from then on) when its RPDO is missing at rpdo_missing_periods SYNCs
in a row, or when SYNC is missing (real time: sync_missing_periods periods; lockstep:
lockstep_sync_timeout_ms of wall-clock time). Target torques beyond max torque 0x6072 are clamped
and counted. An exception while handling a frame or a watchdog faults every drive (EMCY 0x6100,
the exception logged): the drives never run on in an unknown state, nor go silent. A fault reset
sends the error-reset EMCY 0x0000 and clears the error register 0x1001."""

from __future__ import annotations

import functools
import logging
import struct
import time
from collections import deque
from collections.abc import Callable

import can
import canopen

from bridge.cia402 import cob_ids
from bridge.cia402 import profile as cia402
from bridge.cia402.codec import Cia402Codec
from bridge.cia402.cob_ids import count_unhandled
from bridge.cia402.config import Cia402Config as DriveConfig, object_dictionary
from bridge.cia402.drive_cycle import DriveCycle
from bridge.cia402.drive_events import DriveEvents, EventTpdo
from bridge.cia402.drive_nmt import DriveNmt
from bridge.cia402.drive_objects import DriveObjects
from bridge.cia402.drive_report import DriveFault, DriveReport
from bridge.cia402.pdo import PdoLayout
from bridge.cia402.profile import DriveStateMachine, State
from bridge.timing import Mode
from bridge.wire import SentFrames
from plant_fmu.plant import PlantFmu, PlantState
from core.hardware import plant_diagnostics, plant_diagnostics_layout, plant_diagnostics_row, plant_events
from core.measurement import MeasurementStage

__all__ = ["DriveFault", "DriveReport", "VirtualDrives"]

log = logging.getLogger(__name__)


class _Joint:
    """One drive's process data; the node's object dictionary holds its configuration."""

    def __init__(self, index: int, node: canopen.LocalNode):
        self.index = index
        self.node = node
        self.machine = DriveStateMachine()
        self.operational = False  # NMT OPERATIONAL, its PDO maps read
        # per TPDO: pack, the values of its objects from the process data, its frame, its payloads sent
        self.tpdos: list[tuple[Callable, Callable, can.Message, deque]] = []  # on every SYNC
        self.event_tpdos: list[EventTpdo] = []  # event-driven (drive_events)
        self.rpdo: PdoLayout | None = None
        self.rpdo_controlword = self.rpdo_target = 0  # positions in the RPDO
        self.immediate = True  # actuation timing, from the RPDO transmission type
        self.target = 0  # per mille, the latest RPDO's, clamped
        self.limited = False  # that target was clamped (statusword bit 11)
        self.rpdo_seen = False  # an RPDO arrived since the last SYNC
        self.rpdo_missed = 0  # SYNCs in a row without one
        self.enabled_at_sync = False
        self.last_rpdo = 0.0  # monotonic s (real time)
        self.rpdo_overdue = 0  # real time: periods without RPDO found at a SYNC, judged once the queue is read


class _RecordingNetwork(canopen.Network):
    """canopen's network, remembering what it sends (SDO responses, EMCY, boot-up) for telling
    echoes from forgeries (canopen documents send_message as the method to override)."""

    def __init__(self, bus: can.BusABC, sent: SentFrames):
        super().__init__(bus)
        self._sent = sent

    def send_message(self, can_id: int, data, remote: bool = False) -> None:
        self._sent.record(can_id, data)  # before the send: an echo cannot come back sooner
        super().send_message(can_id, data, remote)


class VirtualDrives(DriveObjects, DriveNmt, DriveCycle, DriveEvents):
    """The virtual drives of all joints over one bus, around one PlantFmu.

    bus: an open python-can bus (the caller owns it). plant: parameters set, reset here at NMT start.
    measurement: the scenario's measurement stage, applied to the sampled state before the codec."""

    def __init__(self, bus: can.BusABC, plant: PlantFmu, config: DriveConfig, measurement: MeasurementStage,
                 mode: Mode = "lockstep"):
        if mode not in ("lockstep", "realtime"):
            raise ValueError(f"mode must be 'lockstep' or 'realtime', got {mode!r}")
        self.bus, self.plant, self.config, self.measurement, self.mode = bus, plant, config, measurement, mode
        self.codec = Cia402Codec(config.joints)  # scaling; the clamp uses 0x6072 as configured
        self.sent = SentFrames()
        self.network = _RecordingNetwork(bus, self.sent)  # no connect(): poll() feeds it
        self.joints: list[_Joint] = []
        for j, drive in enumerate(config.joints):
            node = canopen.LocalNode(drive.node_id, object_dictionary(config.eds_path, drive.node_id))
            node.set_data(cia402.RATED_TORQUE, 0, struct.pack("<L", drive.rated_torque_mnm))  # motor data
            default_max = node.object_dictionary[cia402.MAX_TORQUE].default
            # the drive's peak torque bounds 0x6072 (drive_objects), its power-on value too
            node.set_data(cia402.MAX_TORQUE, 0, struct.pack("<H", min(default_max, drive.max_torque_permille)))
            self.network.add_node(node)
            node.add_read_callback(lambda index, subindex, od, j=j: self._on_sdo_read(j, index))
            node.add_write_callback(lambda index, subindex, od, data, j=j: self._on_sdo_write(j, index, data))
            self.joints.append(_Joint(j, node))
        n = len(self.joints)
        self.report = DriveReport(clamped=[0] * n)
        self._node_index = {jt.node.id: jt for jt in self.joints}
        self._running = False  # the simulation: some node OPERATIONAL and the plant reset
        self._k = -1  # index of the last SYNC since the plant reset
        self._t_base, self._k_base, self._cycle_us, self._dt = 0.0, 0, 0, 0.0  # drive_nmt._set_period
        self._state: PlantState | None = None
        self._pending = [0] * n  # per mille, next_period actuation: what the next step applies
        self._applied = [0] * n  # per mille, acting over the current period
        self._wire_state = ([0] * n, [0] * n)  # (counts, velocity units) last sampled
        self._last_sync = time.monotonic()
        self._sync_us = 0  # lockstep: the SYNC periods served, us (drive_events' clock)
        self._event_joints: list[_Joint] = []  # OPERATIONAL ones with event-driven TPDOs
        self._max_torque = [int(m) for m in self.codec.max_torque_permille]  # 0x6072 per joint, as configured
        self._plant_failed: str | None = None
        self._handlers: dict[int, callable] = {}
        self._own_ids: frozenset[int] = frozenset()
        self._was_operational = False
        self._sync_armed = False
        self._rpdo_overdue = False  # real time: some drive's RPDO overdue, to judge with the queue read
        self._sync_timeout_s = config.timing.lockstep_sync_timeout_ms / 1e3
        self._rebuild_tables()

    # --- life cycle ------------------------------------------------------------------------------
    def boot(self) -> None:
        """Power-on: boot-up message, PRE-OPERATIONAL, heartbeat per 0x1017 (0 until configured)."""
        for jt in self.joints:
            jt.node.nmt.send_command(0x81)  # -> INITIALISING: sends the boot-up frame
            jt.node.nmt.send_command(0x80)  # -> PRE-OPERATIONAL: starts the heartbeat producer
            self._record_heartbeat(jt)

    def close(self) -> None:
        for jt in self.joints:
            jt.node.nmt.stop_heartbeat()

    @property
    def all_released(self) -> bool:
        """True once the nodes went OPERATIONAL and all left it again (the master ended its session)."""
        return self._was_operational and not any(jt.node.nmt.state == "OPERATIONAL" for jt in self.joints)

    # --- frames ----------------------------------------------------------------------------------
    def poll(self, timeout_s: float) -> bool:
        """Handle at most one frame, waiting up to timeout_s (less when the SYNC watchdog is due).
        True if it came from another node: the drives' own frames echoed back (udp_multicast
        delivers a sender's frames to itself) are no sign of a master."""
        msg = None
        if self._rpdo_overdue:  # real time: the RPDO watchdog waits for what is queued (drive_cycle)
            msg = self.bus.recv(0.0)
            if msg is None:
                self._guarded("the RPDO watchdog", self._judge_overdue_rpdos)
        if msg is None:
            if self._sync_armed and timeout_s > 0:
                timeout_s = max(0.0, min(timeout_s, self._last_sync + self._sync_timeout_s - time.monotonic()))
            msg = self.bus.recv(timeout_s)
        if msg is not None:
            self.handle(msg)
        self.check_watchdogs()  # (a SYNC just handled has moved _last_sync)
        return msg is not None and msg.arbitration_id not in self._own_ids

    def check_watchdogs(self) -> None:
        """The SYNC watchdog: drives with torque enabled fault when SYNC stays away too long."""
        if self._sync_armed and time.monotonic() >= self._last_sync + self._sync_timeout_s:
            self._guarded("the SYNC watchdog", self._sync_lost)

    def _guarded(self, what: str, watchdog: Callable[[], None]) -> None:
        try:
            watchdog()
        except Exception as error:  # e.g. the bus refusing the EMCY: the drives still end in fault
            self._internal_error(what, error)

    def handle(self, msg: can.Message) -> None:
        """One frame (from poll(), or from a synchronous bus in the sender's thread), counted once."""
        self.report.frames += 1
        try:
            if msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame or msg.is_fd:  # wire.is_unsupported
                self.report.wire.unsupported_frame += 1
                return
            handler = self._handlers.get(msg.arbitration_id)
            if handler is None:
                self._unhandled(msg)
                return
            handler(msg)
        except Exception as error:
            self._internal_error(f"frame 0x{msg.arbitration_id:03X} {bytes(msg.data).hex()}", error)

    def _unhandled(self, msg: can.Message) -> None:
        cob_id = msg.arbitration_id
        if cob_id in self._own_ids:  # an id these drives transmit on
            if self.sent.is_echo(cob_id, msg.data):
                self.report.wire.own_echo += 1
            else:
                self.report.wire.forged_own_id += 1
            return
        count_unhandled(self.report.wire, cob_id, self._node_index)

    def _rebuild_tables(self) -> None:
        handlers = {cob_ids.SYNC_ID: self._on_sync, cob_ids.NMT_ID: self._on_nmt}
        own = set()
        for jt in self.joints:
            n = jt.node.id
            handlers[cob_ids.SDO_RX_BASE + n] = self._on_sdo_request
            own.update((cob_ids.SDO_TX_BASE + n, cob_ids.HEARTBEAT_BASE + n, cob_ids.EMCY_BASE + n))
            own.update(base + n for base in cob_ids.TPDO_BASE.values())
            own.update(msg.arbitration_id for _, _, msg, _ in jt.tpdos)
            own.update(event.msg.arbitration_id for event in jt.event_tpdos)
            if jt.rpdo is not None and jt.operational:
                handlers[jt.rpdo.cob_id] = functools.partial(self._on_rpdo, jt)
            for number, base in cob_ids.RPDO_BASE.items():
                if 0x1400 + number - 1 in jt.node.object_dictionary and not jt.operational:
                    handlers.setdefault(base + n, self._not_operational)  # CiA 301: no PDOs outside OPERATIONAL
                else:  # no such RPDO (RPDO2-4 of this EDS), or not the one mapped: no use for it
                    handlers.setdefault(base + n, self._unused_rpdo)
        self._handlers, self._own_ids = handlers, frozenset(own)
        self._event_joints = [jt for jt in self.joints if jt.event_tpdos and jt.operational]

    def _not_operational(self, msg: can.Message) -> None:
        self.report.wire.not_operational += 1

    def _unused_rpdo(self, msg: can.Message) -> None:
        self.report.wire.unknown_id += 1

    def _on_sdo_request(self, msg: can.Message) -> None:
        if msg.dlc != 8:
            self.report.wire.wrong_length += 1
            return
        self.report.sdo_requests += 1
        self.network.notify(msg.arbitration_id, msg.data, msg.timestamp)  # canopen's SDO server (aborts garbage)

    def _zero(self, jt: _Joint) -> None:
        jt.target = 0
        self._pending[jt.index] = self._applied[jt.index] = 0

    # --- faults ----------------------------------------------------------------------------------
    def _fault(self, jt: _Joint, code: int, text: str) -> None:
        jt.machine.fault(code)
        self._zero(jt)
        self._arm_sync_watchdog()
        self.report.faults.append(DriveFault(self._k, jt.index, code, text))
        register = cia402.error_register(code)
        jt.node.set_data(0x1001, 0, bytes([register]))
        log.warning("drive %s (node %d): fault 0x%04X: %s", self.config.joints[jt.index].name, jt.node.id, code, text)
        jt.node.emcy.send(code, register)
        self._state_changed(jt)  # the statusword after the EMCY, where it is event-driven

    def _fault_reset(self, jt: _Joint) -> None:
        """A fault reset left FAULT: error register cleared, the error-reset EMCY (CiA 301)."""
        self.report.fault_resets += 1
        jt.node.set_data(0x1001, 0, bytes([0]))
        jt.node.emcy.reset(0)

    def _internal_error(self, where: str, error: Exception) -> None:
        """An exception of the drive software: every drive not in fault yet faults (EMCY 0x6100)."""
        self.report.internal_errors += 1
        running = [jt for jt in self.joints if jt.machine.state is not State.FAULT]
        # the traceback once per fault, not once per frame of a failure that repeats (a bus gone)
        log.log(logging.ERROR if running else logging.DEBUG, "virtual drives: internal error handling %s",
                where, exc_info=error)
        text = f"internal error handling {where}: {type(error).__name__}: {error}"
        self._plant_failed = self._plant_failed or text  # the simulation's state is unknown: no more steps
        for jt in running:
            try:
                self._fault(jt, cia402.EMCY_SOFTWARE, text)
            except Exception as again:  # the EMCY could not be sent: the state is FAULT all the same
                log.error("drive node %d: EMCY not sent: %s", jt.node.id, again)

    # --- what the plant side knows ---------------------------------------------------------------
    def diagnostics(self) -> dict:
        """The true state at the last sampling instant (the keys DirectHardware.diagnostics has)."""
        s = self._state
        if s is None:
            return {}
        return plant_diagnostics(s)

    def diagnostics_layout(self) -> dict:
        """diagnostics()' names and shapes (the run loop's flat-row path)."""
        return {} if self._state is None else plant_diagnostics_layout(self._state)

    def diagnostics_row(self) -> list[float]:
        """diagnostics()' values, flat, in diagnostics_layout()'s order."""
        return [] if self._state is None else plant_diagnostics_row(self._state)

    def events(self) -> list:
        """The plant FMU's events and warnings since the last call (core.events.Event)."""
        return plant_events(self.plant.take_messages())

    def states(self) -> list[State]:
        return [jt.machine.state for jt in self.joints]

    def applied_torque_nm(self):
        return self.codec.torque_from_wire(self._applied)
