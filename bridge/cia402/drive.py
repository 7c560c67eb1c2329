"""Plant side: the virtual CiA 402 drives of all joints (one canopen LocalNode each) around ONE plant FMU.

Time is the SYNC's. On SYNC k+1 the drives take the torque the RPDOs of period k commanded (per
the actuation timing their RPDO transmission type gives: 255 "immediate", it acts over
[t_k, t_k+1]; 1 "next_period", it acts from t_k+1 on), step the FMU from t_k over one period,
sample the state at t_k+1 (+ the scenario's measurement noise), quantize it in the codec and send
their TPDOs. The first SYNC after NMT start samples the state the FMU was reset to at t0 (0x2000).
In lockstep the SYNC paces simulated time as fast as the master sends it; in real time the
master's periodic SYNC paces it, so the FMU advances in real time.

canopen does NMT, SDO (server), the heartbeat producer, EMCY and reads the PDO maps the master
configured; the per-SYNC PDO frames are packed with bridge.cia402.pdo layouts from those maps. Frames are
read by poll() in the caller's thread (the main thread of `sofntsm drive`, a thread of bridge.inprocess),
or handed to handle() by a synchronous bus (bridge.lockstep): no Notifier thread in between.

Safety: a drive produces torque only in OPERATION ENABLED. The watchdog faults it (statusword
fault bit, EMCY, zero torque from then on) when its RPDO is missing at rpdo_missing_periods SYNCs
in a row, or when SYNC is missing (real time: sync_missing_periods periods; lockstep:
lockstep_sync_timeout_ms of wall-clock time). Target torques beyond max torque 0x6072 are clamped
and counted. The object dictionary's SDO callbacks are in drive_objects."""

from __future__ import annotations

import logging
import struct
import time
from dataclasses import dataclass, field

import can
import canopen
import numpy as np
from canopen.nmt import COMMAND_TO_STATE
from canopen.sdo import SdoAbortedError

from bridge.cia402 import cob_ids
from bridge.cia402 import profile as cia402
from bridge.cia402.codec import Cia402Codec
from bridge.cia402.cob_ids import count_unhandled
from bridge.cia402.config import Cia402Config as DriveConfig
from bridge.cia402.drive_objects import EMCY_SOFTWARE, DriveObjects
from bridge.cia402.pdo import PdoLayout, PdoLayoutError
from bridge.cia402.profile import DriveStateMachine, State
from bridge.timing import Mode
from bridge.wire import WireCounters, is_unsupported
from plant_fmu.plant import PlantError, PlantFmu, PlantState
from core.hardware import plant_diagnostics, plant_events
from core.measurement import MeasurementStage

log = logging.getLogger(__name__)

# TPDO-mappable process data: position in the tuple _send_tpdos builds at each SYNC
_PROCESS_DATA = {cia402.POSITION_ACTUAL: 0, cia402.VELOCITY_ACTUAL: 1, cia402.STATUSWORD: 2, cia402.TORQUE_ACTUAL: 3}


@dataclass
class DriveFault:
    sync_index: int  # of the SYNC handled (or last handled), 0 = the first after NMT start
    joint: int
    code: int  # EMCY error code
    text: str


@dataclass
class DriveReport:
    syncs: int = 0
    tpdos_sent: int = 0
    rpdos_taken: int = 0
    clamped: list[int] = field(default_factory=list)  # per joint: target torques clamped to max torque
    faults: list[DriveFault] = field(default_factory=list)
    wire: WireCounters = field(default_factory=WireCounters)


class _Joint:
    """One drive's process data; the node's object dictionary holds its configuration."""

    def __init__(self, index: int, node: canopen.LocalNode):
        self.index = index
        self.node = node
        self.machine = DriveStateMachine()
        self.tpdos: list[tuple[PdoLayout, can.Message]] = []
        self.rpdo: PdoLayout | None = None
        self.rpdo_controlword = self.rpdo_target = 0  # positions in the RPDO
        self.immediate = True  # actuation timing, from the RPDO transmission type
        self.target = 0  # per mille, the latest RPDO's, clamped
        self.limited = False  # that target was clamped (statusword bit 11)
        self.rpdo_seen = False  # an RPDO arrived since the last SYNC
        self.rpdo_missed = 0  # SYNCs in a row without one
        self.enabled_at_sync = False
        self.last_rpdo = 0.0  # monotonic s (real time)


class VirtualDrives(DriveObjects):
    """The virtual drives of all joints over one bus, around one PlantFmu.

    bus: an open python-can bus (the caller owns it). plant: parameters set, reset here at NMT start.
    measurement: the scenario's measurement stage, applied to the sampled state before the codec."""

    def __init__(self, bus: can.BusABC, plant: PlantFmu, config: DriveConfig, measurement: MeasurementStage,
                 mode: Mode = "lockstep"):
        if mode not in ("lockstep", "realtime"):
            raise ValueError(f"mode must be 'lockstep' or 'realtime', got {mode!r}")
        self.bus, self.plant, self.config, self.measurement, self.mode = bus, plant, config, measurement, mode
        self.codec = Cia402Codec(config.joints)  # scaling; the clamp uses 0x6072 as configured
        self.network = canopen.Network(bus)  # no connect(): poll() feeds it
        self.joints: list[_Joint] = []
        for j, drive in enumerate(config.joints):
            node = canopen.LocalNode(drive.node_id, canopen.import_od(str(config.eds_path), drive.node_id))
            node.set_data(cia402.RATED_TORQUE, 0, struct.pack("<L", drive.rated_torque_mnm))  # motor data
            self.network.add_node(node)
            node.add_read_callback(lambda index, subindex, od, j=j: self._on_sdo_read(j, index))
            node.add_write_callback(lambda index, subindex, od, data, j=j: self._on_sdo_write(j, index, data))
            self.joints.append(_Joint(j, node))
        n = len(self.joints)
        self.report = DriveReport(clamped=[0] * n)
        self._node_index = {jt.node.id: jt for jt in self.joints}
        self._running = False  # all nodes OPERATIONAL and the plant reset
        self._k = -1  # index of the last SYNC since the plant reset
        self._t0 = 0.0
        self._dt = 0.0
        self._state: PlantState | None = None
        self._pending = [0] * n  # per mille, next_period actuation: what the next step applies
        self._applied = [0] * n  # per mille, acting over the current period
        self._wire_state = ([0] * n, [0] * n)  # (counts, velocity units) last sampled
        self._last_sync = time.monotonic()
        self._max_torque = self.codec.max_torque_permille.copy()
        self._plant_failed: str | None = None
        self._handlers: dict[int, callable] = {}
        self._own_ids: frozenset[int] = frozenset()
        self._was_operational = False
        self._sync_armed = False
        self._sync_timeout_s = config.timing.lockstep_sync_timeout_ms / 1e3
        self._rebuild_tables()

    # --- life cycle ------------------------------------------------------------------------------
    def boot(self) -> None:
        """Power-on: boot-up message, PRE-OPERATIONAL, heartbeat per 0x1017 (0 until configured)."""
        for jt in self.joints:
            jt.node.nmt.send_command(0x81)  # -> INITIALISING: sends the boot-up frame
            jt.node.nmt.send_command(0x80)  # -> PRE-OPERATIONAL: starts the heartbeat producer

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
            self._sync_lost()

    def handle(self, msg: can.Message) -> None:
        """One frame (from poll(), or from a synchronous bus in the sender's thread)."""
        if is_unsupported(msg):
            self.report.wire.unsupported_frame += 1
            return
        handler = self._handlers.get(msg.arbitration_id)
        if handler is None:
            count_unhandled(self.report.wire, msg.arbitration_id, self._node_index, self._own_ids)
            return
        handler(msg)

    def _to_canopen(self, msg: can.Message) -> None:
        """A frame for canopen's NMT slaves or SDO servers; content they refuse is counted, not raised."""
        try:
            self.network.notify(msg.arbitration_id, msg.data, msg.timestamp)
        except (struct.error, ValueError, KeyError, IndexError, SdoAbortedError) as error:
            self.report.wire.malformed += 1
            log.debug("frame 0x%X %s refused: %s", msg.arbitration_id, msg.data.hex(), error)

    def _rebuild_tables(self) -> None:
        handlers = {cob_ids.SYNC_ID: self._on_sync, cob_ids.NMT_ID: self._on_nmt}
        own = set()
        for jt in self.joints:
            n = jt.node.id
            handlers[cob_ids.SDO_RX_BASE + n] = self._on_sdo_request
            own.update((cob_ids.SDO_TX_BASE + n, cob_ids.HEARTBEAT_BASE + n, cob_ids.EMCY_BASE + n))
            own.update(base + n for base in cob_ids.TPDO_BASE.values())
            own.update(layout.cob_id for layout, _, _ in jt.tpdos)
            for base in cob_ids.RPDO_BASE.values():  # PDOs outside OPERATIONAL: not processed (CiA 301)
                handlers.setdefault(base + n, self._drop)
            if jt.rpdo is not None and jt.node.nmt.state == "OPERATIONAL":
                handlers[jt.rpdo.cob_id] = lambda msg, jt=jt: self._on_rpdo(jt, msg)
        self._handlers, self._own_ids = handlers, frozenset(own)

    def _drop(self, msg: can.Message) -> None:
        pass

    def _on_sdo_request(self, msg: can.Message) -> None:
        if msg.dlc != 8:
            self.report.wire.wrong_length += 1
            return
        self._to_canopen(msg)  # canopen's SDO server (it answers garbage with an SDO abort)

    def _on_nmt(self, msg: can.Message) -> None:
        if msg.dlc != 2:
            self.report.wire.wrong_length += 1
            return
        command, target = msg.data[0], msg.data[1]
        if target != 0 and target not in self._node_index:
            return  # for another node on the bus
        if command not in COMMAND_TO_STATE:
            self.report.wire.malformed += 1
            return
        before = {jt.node.id: jt.node.nmt.state for jt in self.joints}
        self._to_canopen(msg)  # canopen's NMT slaves
        for jt in self.joints:
            old, new = before[jt.node.id], jt.node.nmt.state
            if new == "INITIALISING":  # reset node / communication: boot again
                jt.node.nmt.send_command(0x81)
                jt.node.nmt.send_command(0x80)
                new = jt.node.nmt.state
            if new == "OPERATIONAL" and old != "OPERATIONAL":
                self._read_pdo_maps(jt)
            elif old == "OPERATIONAL" and new != "OPERATIONAL":
                self._leave_operational(jt)
        self._rebuild_tables()
        operational = all(jt.node.nmt.state == "OPERATIONAL" for jt in self.joints)
        if operational and not self._running:
            self._start_simulation()
        elif not operational:
            self._running = False

    def _read_pdo_maps(self, jt: _Joint) -> None:
        """The PDO maps as the master configured them over SDO (canopen reads them locally)."""
        node = jt.node
        node.tpdo.read()
        node.rpdo.read()
        jt.tpdos = []
        for m in node.tpdo.map.values():
            if m.enabled and m.map:
                try:
                    layout = PdoLayout(m)
                except PdoLayoutError as error:  # not sent; the master will miss it and stop
                    log.warning("node %d: %s", node.id, error)
                    continue
                # per mapped object: where its value comes from at each SYNC (_PROCESS_DATA), or a
                # constant read from the object dictionary now
                sources = tuple(_PROCESS_DATA.get(index, ("od", self._od_value(node, index, sub)))
                                for index, sub in layout.objects)
                jt.tpdos.append((layout, sources, can.Message(arbitration_id=m.cob_id, is_extended_id=False)))
        jt.rpdo = None
        for m in node.rpdo.map.values():
            if not (m.enabled and m.map):
                continue
            try:  # an RPDO without controlword and target torque cannot drive: enabling is refused
                layout = PdoLayout(m)
                jt.rpdo_controlword = layout.position(cia402.CONTROLWORD)
                jt.rpdo_target = layout.position(cia402.TARGET_TORQUE)
            except PdoLayoutError:
                continue
            jt.rpdo = layout
            jt.immediate = cia402.ACTUATION_BY_RPDO_TRANSMISSION.get(m.trans_type, "next_period") == "immediate"
        self._was_operational = True

    def _leave_operational(self, jt: _Joint) -> None:
        if jt.machine.state in (State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE, State.SWITCHED_ON,
                                State.READY_TO_SWITCH_ON):
            jt.machine.state = State.SWITCH_ON_DISABLED  # no process data, no power
        self._zero(jt)
        self._arm_sync_watchdog()

    def _start_simulation(self) -> None:
        first = self.joints[0].node
        self._t0 = float(self._od_value(first, cia402.SIMULATION_START_TIME))
        self._dt = self._od_value(first, cia402.CYCLE_PERIOD) / 1e6  # us -> s, exact for whole us
        try:
            self._state = self.plant.reset(self._t0)
        except PlantError as error:  # e.g. a start time 0x2000 the FMU refuses: no simulation, no torque
            log.warning("plant reset at t0 = %r s failed: %s", self._t0, error)
            for jt in self.joints:
                self._fault(jt, EMCY_SOFTWARE, f"plant FMU reset failed: {error}")
            return
        self.measurement.reset()
        self._k = -1
        for jt in self.joints:
            self._zero(jt)
            jt.rpdo_missed, jt.rpdo_seen, jt.enabled_at_sync = 0, False, False
            self._max_torque[jt.index] = self._od_value(jt.node, cia402.MAX_TORQUE)
        self._plant_failed = None
        self._running = True
        self._arm_sync_watchdog()

    def _zero(self, jt: _Joint) -> None:
        jt.target = 0
        self._pending[jt.index] = self._applied[jt.index] = 0

    # --- the cycle -------------------------------------------------------------------------------
    def _on_rpdo(self, jt: _Joint, msg: can.Message) -> None:
        if msg.dlc != jt.rpdo.length:
            self.report.wire.wrong_length += 1
            return
        values = jt.rpdo.unpack(msg.data)
        self._apply_controlword(jt, values[jt.rpdo_controlword])
        jt.rpdo_seen = True
        jt.last_rpdo = self._last_sync if self.mode == "lockstep" else time.monotonic()
        self.report.rpdos_taken += 1
        if not jt.machine.torque_enabled:
            self._zero(jt)
            return
        target, limit = values[jt.rpdo_target], int(self._max_torque[jt.index])
        clamped = min(max(target, -limit), limit)  # the codec's limit_torque, for one joint
        jt.limited = clamped != target
        if jt.limited:
            self.report.clamped[jt.index] += 1
        jt.target = clamped

    def _on_sync(self, msg: can.Message) -> None:
        if msg.dlc > 1:  # SYNC carries no data or a 1-byte counter
            self.report.wire.wrong_length += 1
            return
        self._last_sync = time.monotonic()
        if not self._running:
            return
        self.report.syncs += 1
        joints = self.joints
        self._k += 1  # this SYNC's index: it samples t_k; the step before ends there
        if self._k > 0:
            limit = self.config.timing.rpdo_missing_periods
            for jt in joints:  # RPDO watchdog: one per period while enabled
                if jt.enabled_at_sync and jt.machine.torque_enabled:
                    if self.mode == "lockstep":  # periods are SYNCs
                        jt.rpdo_missed = 0 if jt.rpdo_seen else jt.rpdo_missed + 1
                    else:  # periods of wall clock: SYNCs may come in bursts after a stall
                        jt.rpdo_missed = int((self._last_sync - jt.last_rpdo) / self._dt)
                    if jt.rpdo_missed >= limit:
                        self._fault(jt, cia402.EMCY_RPDO_TIMEOUT, f"no RPDO for {jt.rpdo_missed} periods")
                jt.rpdo_seen = False
            if self._plant_failed is None:
                self._advance()
        changed = False
        for jt in joints:
            enabled = jt.machine.torque_enabled
            if enabled != jt.enabled_at_sync:
                changed = True
                if enabled:
                    jt.last_rpdo = self._last_sync  # the RPDO watchdog starts with the first SYNC enabled
                jt.enabled_at_sync = enabled
        if changed:
            self._arm_sync_watchdog()
        self._send_tpdos()  # after a plant failure too: the statusword tells the master

    def _advance(self) -> None:
        """Step the FMU over [t_k-1, t_k] (k: this SYNC) with the torque the actuation timing gives."""
        pending, applied = self._pending, self._applied
        for jt in self.joints:
            j = jt.index
            commanded = jt.target if jt.machine.torque_enabled else 0
            if jt.immediate:
                applied[j] = commanded
            else:
                applied[j], pending[j] = pending[j], commanded
            if not jt.machine.torque_enabled:
                applied[j] = pending[j] = 0
        t = self._t0 + (self._k - 1) * self._dt  # never accumulated: t_k = t0 + k dt
        try:
            self._state = self.plant.step(t, self._dt, self.codec.torque_from_wire(applied))
        except PlantError as error:
            self._plant_failed = str(error)
            for jt in self.joints:
                self._fault(jt, EMCY_SOFTWARE, f"plant FMU failed: {error}")

    def _send_tpdos(self) -> None:
        t = self._t0 + self._k * self._dt
        state = self._state
        q, qdot = self.measurement(t, state.q, state.qdot)
        counts, units = self._wire_state = self.codec.state_to_wire(q, qdot)
        send = self.bus.send
        for jt in self.joints:
            j = jt.index
            data = (counts[j], units[j], jt.machine.statusword(jt.limited), self._applied[j])
            for layout, sources, msg in jt.tpdos:
                msg.data = layout.pack(*[data[s] if s.__class__ is int else s[1] for s in sources])
                msg.dlc = layout.length  # data as bytes: `virtual` deep-copies a bytearray slowly
                send(msg)
            self.report.tpdos_sent += len(jt.tpdos)

    # --- faults ----------------------------------------------------------------------------------
    def _arm_sync_watchdog(self) -> None:
        # from the first SYNC a drive sees enabled: enabling all drives may take longer than the timeout
        self._sync_armed = any(jt.machine.torque_enabled and jt.enabled_at_sync for jt in self.joints)
        timing = self.config.timing
        if self.mode == "realtime" and self._dt > 0:
            self._sync_timeout_s = timing.sync_missing_periods * self._dt
        else:
            self._sync_timeout_s = timing.lockstep_sync_timeout_ms / 1e3

    def _sync_lost(self) -> None:
        for jt in self.joints:
            if jt.machine.torque_enabled:
                self._fault(jt, cia402.EMCY_COMMUNICATION, "SYNC lost")

    def _fault(self, jt: _Joint, code: int, text: str) -> None:
        jt.machine.fault(code)
        self._zero(jt)
        self._arm_sync_watchdog()
        self.report.faults.append(DriveFault(self._k, jt.index, code, text))
        jt.node.set_data(0x1001, 0, bytes([cia402.ERROR_REGISTER_COMMUNICATION]))
        jt.node.emcy.send(code, cia402.ERROR_REGISTER_COMMUNICATION)
        log.warning("drive %s (node %d): fault 0x%04X: %s", self.config.joints[jt.index].name, jt.node.id, code, text)

    # --- what the plant side knows ---------------------------------------------------------------
    def diagnostics(self) -> dict[str, np.ndarray | float]:
        """The true state at the last sampling instant (the keys DirectHardware.diagnostics has)."""
        s = self._state
        if s is None:
            return {}
        return plant_diagnostics(s)

    def events(self) -> list:
        """The plant FMU's events and warnings since the last call (core.events.Event)."""
        return plant_events(self.plant.take_messages())

    def states(self) -> list[State]:
        return [jt.machine.state for jt in self.joints]

    def applied_torque_nm(self) -> np.ndarray:
        return self.codec.torque_from_wire(self._applied)
