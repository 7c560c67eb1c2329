"""Controller side: the bus master, a HardwareInterface over CiA 402 drives in cyclic synchronous torque.

start() brings the drives up with canopen (SDO configuration: mode 10, cycle period 0x1006, max
torque, PDO maps, heartbeat producer; NMT start; the enable sequence, with fault reset first if a
drive is in fault). read() serves one SYNC period: in lockstep it sends the SYNC itself and waits
for every joint's TPDOs; in real time the SYNC comes from a periodic send task (the kernel's BCM
on socketcan) and read() serves the newest complete period. write(tau) sends the RPDOs (controlword
"enable operation" + target torque per mille).

Faults end the run in the safe state: a SafeStop with a clear message when a joint's TPDOs are
missing past their timeout, a heartbeat is lost or reports a state other than OPERATIONAL, a drive
reports a fault or leaves operation enabled, or the torque is not finite (it never reaches the
wire). run_loop then calls stop(): zero torque and "disable operation" to every drive.

Unexpected frames are counted (bridge.wire) and ignored."""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import can
import canopen
import numpy as np
from canopen.network import MessageListener
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from bridge import cia402
from bridge.busload import CycleLoad, check_bus_load, cia402_cycle_lengths, cycle_load, frame_bits
from bridge.cia402 import State, is_operation_enabled, state_from_statusword
from bridge.codec import Cia402Codec
from bridge.drive_config import DriveConfig
from bridge.pdo import PdoLayout
from bridge.timing import MODES, CycleTimes, Mode, freeze_collector, percentiles_us, period_us, release_collector
from bridge.wire import WireCounters, count_unhandled, is_unsupported
from core.hardware import JointSample, SafeStop, check_torque

_FRAME_BITS = [frame_bits(n) for n in range(9)]
_EMCY_TEXT = {cia402.EMCY_RPDO_TIMEOUT: "RPDO timeout", cia402.EMCY_COMMUNICATION: "SYNC lost",
              0x6100: "internal software (plant FMU failed)"}
_NMT_OPERATIONAL = 5


class DriveSetupError(RuntimeError):
    """Bringing the drives up failed; the message names the joint, its node and the problem."""


class Cia402Master:
    """HardwareInterface over a CAN bus. One instance per bus; start() may be called again after stop().

    diagnostics: where the plant side's true state comes from when it is in this process (the
    virtual drives), for traces; None: no diagnostics, as with real drives. events: likewise, the
    plant side's events (core.events.Event) since the last call; None: none, as with real drives.
    inline_drives (lockstep, in-process only): virtual drives whose pump() this thread runs after
    sending each period's frames, instead of their own thread (bridge.drive.VirtualDrives)."""

    def __init__(self, bus: can.BusABC, config: DriveConfig, period_s: float, actuation: str = "immediate",
                 mode: Mode = "lockstep", torque_limit_nm=(), diagnostics: Callable[[], dict] | None = None,
                 events: Callable[[], list] | None = None,
                 startup_timeout_s: float = 10.0, bus_name: str = "", inline_drives=None):
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        if actuation not in cia402.RPDO_TRANSMISSION:
            raise ValueError(f"actuation must be one of {', '.join(cia402.RPDO_TRANSMISSION)}, got {actuation!r}")
        self.bus, self.config, self.period_s, self.actuation, self.mode = bus, config, period_s, actuation, mode
        self.bus_name = bus_name or getattr(bus, "channel_info", "bus")
        self.cycle_us = period_us(period_s)
        self.n_joints = len(config.joints)
        self.codec = Cia402Codec(config.joints, torque_limit_nm)
        self.network = canopen.Network(bus)  # no connect(): a Notifier runs only during start()
        self.nodes: list[canopen.RemoteNode] = []
        for joint in config.joints:
            node = self.network.add_node(joint.node_id, canopen.import_od(str(config.eds_path), joint.node_id))
            node.sdo.RESPONSE_TIMEOUT = config.timing.sdo_timeout_ms / 1e3
            self.nodes.append(node)
        self.cycle_load: CycleLoad = cycle_load(
            cia402_cycle_lengths(self.n_joints, self._pdo_lengths(cia402.TPDO_LAYOUT),
                                 self._pdo_lengths(cia402.RPDO_LAYOUT)), period_s, config.bitrate)
        check_bus_load(self.cycle_load, config.max_bus_load_percent, f"{config.path}")
        self._diagnostics = diagnostics
        self._events = events
        if inline_drives is not None and mode != "lockstep":
            raise ValueError("inline drives need lockstep: in real time the drives run on their own")
        self._inline = inline_drives
        self.startup_timeout_s = startup_timeout_s
        self._heartbeat_state = [None] * self.n_joints  # NMT state in the last heartbeat
        self._reported_operational = [False] * self.n_joints  # since the NMT start of this run
        for j, node in enumerate(self.nodes):
            node.nmt.add_heartbeat_callback(lambda state, j=j: self._on_heartbeat(j, state))
        self._sync_msg = can.Message(arbitration_id=cia402.SYNC_ID, is_extended_id=False)
        self._sync_msg.data = b""  # bytes, not the bytearray Message makes: cheaper to copy on `virtual`
        self._rpdo_msgs = [can.Message(arbitration_id=node.id + cia402.RPDO_BASE[1], data=bytes(4),
                                       is_extended_id=False) for node in self.nodes]
        self._started = False
        self._stopped = True
        self._sync_task = None
        self._reset_run_state(0.0)

    def _pdo_lengths(self, layout: dict) -> tuple[int, ...]:
        od = self.nodes[0].object_dictionary
        return tuple(sum(len(od[index]) for index in objects) // 8 for objects in layout.values())

    def _reset_run_state(self, t0: float) -> None:
        self._t0, self._k = t0, 0
        self.wire = WireCounters()
        self.times = CycleTimes(self.period_s)
        self._frames = self._bits = 0
        # periods whose TPDOs had a drive's "internal limit active" (statusword bit 11): the torque
        # commanded the period before was clamped to the drive's max torque
        self.clamped_commands = 0
        self._cyclic_start = time.monotonic()
        self._tpdo_seen: dict[int, float] = {}  # real time: cob_id -> when it last came (monotonic)
        self._statusword = [0] * self.n_joints
        self._counts = [0] * self.n_joints
        self._units = [0] * self.n_joints
        self._last_values: dict[int, tuple] = {}  # cob_id -> unpacked TPDO of the period served
        # real time: the newest SYNC seen, the period served last, the newest complete period
        self._sync_index = self._served = -1
        self._sync_time = 0.0
        self._pending_rt: set[int] = set()
        self._rt_values: dict[int, tuple] = {}
        self._complete_for: int | None = None
        self._complete_values: dict[int, tuple] = {}
        self._complete_times = (0.0, 0.0)

    # --- start-up -------------------------------------------------------------------------------
    def start(self, t0: float) -> None:
        self.stop()
        self._reset_run_state(t0)
        notifier = can.Notifier(self.bus, [MessageListener(self.network)], timeout=0.02)
        try:
            deadline = time.monotonic() + self.startup_timeout_s
            for j, node in enumerate(self.nodes):
                self._wait_for_drive(j, node, deadline)
            for node in self.nodes:
                node.nmt.state = "PRE-OPERATIONAL"
            for j, node in enumerate(self.nodes):
                self._configure(j, node, t0)
            self._reported_operational = [False] * self.n_joints
            for node in self.nodes:
                node.nmt.state = "OPERATIONAL"
            for j, node in enumerate(self.nodes):
                self._enable(j, node)
        except (SdoCommunicationError, SdoAbortedError, DriveSetupError, can.CanError) as error:
            self._send_safe_rpdos()
            if isinstance(error, DriveSetupError):
                raise
            raise DriveSetupError(f"bringing up the drives on {self.bus_name} failed: {error}") from None
        finally:
            notifier.stop(2.0)
        self._build_tables()
        self._stopped = False
        self._started = True
        self._cyclic_start = time.monotonic()
        self._hb_reference = time.time()
        self._hb_checked = 0.0
        if self._inline is not None:
            self._inline.enter_inline()
        if self.mode == "realtime":
            # the first TPDOs get half a second (the SYNC task and the drives start up)
            first = time.monotonic() + max(0.0, 0.5 - self.config.timing.tpdo_missing_periods * self.period_s)
            self._tpdo_seen = dict.fromkeys(self._expected, first)
            freeze_collector()
            self.network.sync.start(self.period_s)  # canopen -> bus.send_periodic (BCM on socketcan)
            self._sync_task = self.network.sync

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
        for maps, layout, base, transmission in (
                (node.tpdo, cia402.TPDO_LAYOUT, cia402.TPDO_BASE, lambda n: cia402.TPDO_TRANSMISSION_EVERY_SYNC),
                (node.rpdo, cia402.RPDO_LAYOUT, cia402.RPDO_BASE, lambda n: cia402.RPDO_TRANSMISSION[self.actuation])):
            for number, objects in layout.items():
                pdo_map = maps[number]
                pdo_map.clear()
                for index in objects:
                    pdo_map.add_variable(index)
                pdo_map.cob_id = base[number] + node.id
                pdo_map.trans_type = transmission(number)
                pdo_map.enabled = True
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

    def _build_tables(self) -> None:
        """The hot path's layouts, from the PDO maps canopen configured."""
        self._tpdo_table = {}  # cob_id -> (joint, layout, which)
        self._pick = []  # per joint: (cob of position/velocity, index), ... for the 4 values
        for j, node in enumerate(self.nodes):
            where = {}
            for number in cia402.TPDO_LAYOUT:
                layout = PdoLayout(node.tpdo[number])
                self._tpdo_table[layout.cob_id] = (j, layout)
                for index, _ in layout.objects:
                    where[index] = (layout.cob_id, layout.position(index))
            self._pick.append(tuple(where[i] for i in (cia402.POSITION_ACTUAL, cia402.VELOCITY_ACTUAL,
                                                       cia402.STATUSWORD, cia402.TORQUE_ACTUAL)))
        self._rpdo_layouts = []
        for j, node in enumerate(self.nodes):
            layout = PdoLayout(node.rpdo[1])
            self._rpdo_layouts.append((layout, layout.position(cia402.CONTROLWORD), layout.position(cia402.TARGET_TORQUE)))
            self._rpdo_msgs[j].arbitration_id = layout.cob_id
        self._heartbeat_ids = {cia402.HEARTBEAT_BASE + node.id for node in self.nodes}
        self._emcy_ids = {cia402.EMCY_BASE + node.id for node in self.nodes}
        self._own_ids = frozenset({cia402.NMT_ID, cia402.SYNC_ID} | {layout.cob_id for layout, _, _ in self._rpdo_layouts}
                                  | {cia402.SDO_RX_BASE + node.id for node in self.nodes})
        self._node_ids = {node.id for node in self.nodes}
        self._expected = frozenset(self._tpdo_table)

    # --- the cycle ------------------------------------------------------------------------------
    def _t(self) -> float:
        return self._t0 + self._k * self.period_s  # never accumulated: t_k = t0 + k dt

    def read(self) -> JointSample:
        if self._stopped:
            raise SafeStop("the bus master is stopped (start() first)")
        if self.mode == "lockstep":
            sync_time = time.time()
            self._send(self._sync_msg)
            self.times.sync.append(sync_time)
            self._collect_lockstep()
        else:
            self._collect_realtime()
        t = self._t()
        self._check_drives(t)
        q, qdot = self.codec.state_from_wire(self._counts, self._units)
        return JointSample(t, q, qdot)

    def write(self, tau: np.ndarray) -> None:
        values = tau.tolist() if isinstance(tau, np.ndarray) else [float(x) for x in tau]
        if not all(map(math.isfinite, values)):
            check_torque(np.asarray(values), self._t())  # raises: a non-finite torque never reaches the wire
        wire = self.codec.torque_to_wire(values)
        for j, (layout, cw_at, tau_at) in enumerate(self._rpdo_layouts):
            values = [0] * len(layout.objects)
            values[cw_at], values[tau_at] = cia402.CW_ENABLE_OPERATION, wire[j]
            msg = self._rpdo_msgs[j]
            msg.data = layout.pack(*values)  # bytes: the virtual bus deep-copies bytearrays slowly
            msg.dlc = layout.length
            self._send(msg)
        self.times.rpdos_out.append(time.time())
        if self.mode == "lockstep":
            self._k += 1

    def _send(self, msg: can.Message) -> None:
        try:
            self.bus.send(msg)
        except can.CanError as error:
            raise SafeStop(f"t = {self._t():.6f} s: cannot send on {self.bus_name}: {error}") from None
        self._frames += 1
        self._bits += _FRAME_BITS[msg.dlc]

    def _collect_lockstep(self) -> None:
        """Frames until every joint's TPDOs of this SYNC are in, within tpdo_timeout_ms (wall clock)."""
        if self._inline is not None:
            self._inline.pump()
        pending = set(self._expected)
        timeout_s = self.config.timing.tpdo_timeout_ms / 1e3
        deadline = time.monotonic() + timeout_s
        recv, table = self.bus.recv, self._tpdo_table
        while pending:
            msg = recv(min(0.05, max(0.0, deadline - time.monotonic())))
            if msg is None:
                self._check_heartbeats(self._t())
                if time.monotonic() >= deadline:
                    raise SafeStop(self._missing_text(pending, f"within {timeout_s * 1e3:g} ms of SYNC"))
                continue
            self._frames += 1
            self._bits += _FRAME_BITS[msg.dlc]
            entry = table.get(msg.arbitration_id)
            if entry is None or is_unsupported(msg):
                self._other(msg)
                self._check_heartbeats(self._t())  # heartbeats keep coming while TPDOs may not
                continue
            j, layout = entry
            if msg.dlc != layout.length:
                self.wire.wrong_length += 1
                continue
            self._store(msg.arbitration_id, layout.unpack(msg.data))
            pending.discard(msg.arbitration_id)
            if not pending:
                self.times.tpdos_in.append(msg.timestamp)

    def _store(self, cob_id: int, values: tuple) -> None:
        self._last_values[cob_id] = values

    def _collect_realtime(self) -> None:
        """Serve the newest SYNC period whose TPDOs are all in; periods left behind count as missed.
        A joint whose TPDOs stop for tpdo_missing_periods periods of wall-clock time is lost (wall
        clock, not SYNCs counted: python-can's thread-based periodic send catches up after a stall
        with a burst of SYNCs). That is judged only with the receive queue empty, so that a stall of
        this thread is not blamed on a drive whose TPDOs wait in the queue (or when the queue has not
        emptied for that long either: a master that cannot keep up is no safer)."""
        limit_s = self.config.timing.tpdo_missing_periods * self.period_s
        drained = time.monotonic()
        while True:
            msg = self.bus.recv(0.0)
            if msg is None or time.monotonic() - drained > limit_s:
                self._check_tpdos_coming(limit_s)
            if msg is None:  # everything that has arrived is read
                drained = time.monotonic()
                if self._complete_for is not None and self._complete_for > self._served:
                    break  # serve the newest complete period
                self._check_heartbeats(self._t())
                msg = self.bus.recv(min(0.01, limit_s))
                if msg is None:
                    continue
            self._frames += 1
            self._bits += _FRAME_BITS[msg.dlc]
            cob = msg.arbitration_id
            if cob == cia402.SYNC_ID and not is_unsupported(msg) and msg.dlc <= 1:
                self._sync_index += 1
                self._sync_time = msg.timestamp
                self.times.sync_seen.append(msg.timestamp)
                self._pending_rt = set(self._expected)
                self._rt_values = {}
                continue
            entry = self._tpdo_table.get(cob)
            if entry is None or is_unsupported(msg):
                self._other(msg)
                continue
            j, layout = entry
            if msg.dlc != layout.length:
                self.wire.wrong_length += 1
                continue
            self._tpdo_seen[cob] = time.monotonic()
            # a TPDO answers the newest SYNC before it, as on the wire; a second one in a period is a
            # drive answering an earlier SYNC late (SYNCs bunched): the newer value replaces the older
            self._rt_values[cob] = layout.unpack(msg.data)
            if cob in self._pending_rt:
                self._pending_rt.discard(cob)
                if not self._pending_rt:
                    self._period_complete(msg.timestamp)
            else:
                self.times.late_tpdos += 1
                if self._complete_for == self._sync_index:
                    self._complete_values[cob] = self._rt_values[cob]
        skipped = self._complete_for - self._served - 1
        if self._served >= 0 and skipped > 0:
            self.times.skipped_cycles += skipped
        self._served = self._complete_for
        self._k = self._served
        self._last_values = self._complete_values
        self.times.sync.append(self._complete_times[0])
        self.times.tpdos_in.append(self._complete_times[1])

    def _check_tpdos_coming(self, limit_s: float) -> None:
        now = time.monotonic()
        for cob, seen in self._tpdo_seen.items():
            if now - seen > limit_s:
                raise SafeStop(self._missing_text({cob}, f"for {(now - seen) * 1e3:.0f} ms "
                                                  f"({self.config.timing.tpdo_missing_periods} periods allowed)"))

    def _period_complete(self, timestamp: float) -> None:
        self._complete_for = self._sync_index
        self._complete_values = dict(self._rt_values)
        self._complete_times = (self._sync_time, timestamp)

    def _other(self, msg: can.Message) -> None:
        """Everything but this period's TPDOs: heartbeats and EMCY to canopen, the rest counted."""
        if is_unsupported(msg):
            self.wire.unsupported_frame += 1
            return
        cob = msg.arbitration_id
        if cob in self._own_ids:  # our own frame back (udp_multicast, receive-own): not traffic twice
            self.wire.own_echo += 1
            self._frames -= 1
            self._bits -= _FRAME_BITS[msg.dlc]
            return
        if cob in self._heartbeat_ids:
            if msg.dlc != 1:
                self.wire.wrong_length += 1
                return
            if msg.data[0] & 0x7F not in canopen.nmt.NMT_STATES:  # canopen would keep it, then trip over it
                self.wire.malformed += 1
                return
            self.network.notify(cob, msg.data, msg.timestamp)  # canopen's heartbeat consumer
        elif cob in self._emcy_ids:
            if msg.dlc != 8:
                self.wire.wrong_length += 1
                return
            self.network.notify(cob, msg.data, msg.timestamp)  # canopen's EMCY consumer
        elif cob in self._tpdo_table:
            self.wire.malformed += 1  # a TPDO in a frame type we do not take (extended id or remote)
        else:
            count_unhandled(self.wire, cob, self._node_ids, self._own_ids)

    # --- fault detection ------------------------------------------------------------------------
    def _check_drives(self, t: float) -> None:
        values = self._last_values
        limited = False
        for j, (pos, vel, sw, ta) in enumerate(self._pick):
            self._counts[j] = values[pos[0]][pos[1]]
            self._units[j] = values[vel[0]][vel[1]]
            statusword = self._statusword[j] = values[sw[0]][sw[1]]
            if statusword & cia402.SW_INTERNAL_LIMIT:
                limited = True
            if is_operation_enabled(statusword):
                continue
            if statusword & cia402.SW_FAULT:
                raise SafeStop(f"t = {t:.6f} s: {self._who(j)} reports a fault (statusword 0x{statusword:04X})"
                               f"{self._emcy_text(j)}")
            state = state_from_statusword(statusword)
            raise SafeStop(f"t = {t:.6f} s: {self._who(j)} left operation enabled: it is in {state.value!r} "
                           f"(statusword 0x{statusword:04X})")
        if limited:
            self.clamped_commands += 1
        self._check_heartbeats(t)

    def _check_heartbeats(self, t: float) -> None:
        now, timeout = time.time(), self.config.timing.heartbeat_timeout_ms / 1e3
        if now - self._hb_checked < 0.002:
            return  # heartbeats come every tens of ms: a check per 2 ms of wall clock is plenty
        self._hb_checked = now
        for j, node in enumerate(self.nodes):
            last = max(node.nmt.timestamp or 0.0, self._hb_reference)
            if now - last > timeout:
                raise SafeStop(f"t = {t:.6f} s: heartbeat of {self._who(j)} lost: none for "
                               f"{(now - last) * 1e3:.0f} ms (timeout {timeout * 1e3:g} ms)")
            # a heartbeat sent before the drive took the NMT start says PRE-OPERATIONAL: the state
            # counts once the drive has reported OPERATIONAL (within the heartbeat timeout)
            state = self._heartbeat_state[j]
            if self._reported_operational[j] and state != _NMT_OPERATIONAL:
                raise SafeStop(f"t = {t:.6f} s: {self._who(j)} heartbeat reports NMT state "
                               f"{canopen.nmt.NMT_STATES.get(state, state)}, not OPERATIONAL")
            if not self._reported_operational[j] and now - self._hb_reference > timeout:
                raise SafeStop(f"t = {t:.6f} s: {self._who(j)} heartbeat has not reported OPERATIONAL "
                               f"within {timeout * 1e3:g} ms of NMT start (last: "
                               f"{canopen.nmt.NMT_STATES.get(state, state)})")

    def _on_heartbeat(self, j: int, state: int) -> None:
        self._heartbeat_state[j] = state
        if state == _NMT_OPERATIONAL:
            self._reported_operational[j] = True

    def _emcy_text(self, j: int) -> str:
        log = self.nodes[j].emcy.log
        if not log:
            return ""
        code = log[-1].code
        return f", EMCY 0x{code:04X} ({_EMCY_TEXT.get(code, log[-1].get_desc())})"

    def _missing_text(self, pending, when: str) -> str:
        missing = []
        for cob in sorted(pending):
            j, layout = self._tpdo_table[cob]
            missing.append(f"{layout.name} (0x{cob:03X}) of {self._who(j)}")
        return f"t = {self._t():.6f} s: no {', '.join(missing)} {when}"

    # --- safe state and the end ------------------------------------------------------------------
    def _send_safe_rpdos(self) -> None:
        """Zero torque and "disable operation" (-> switched on) to every drive; best effort."""
        for j, node in enumerate(self.nodes):
            layout = PdoLayout(node.rpdo[1]) if node.rpdo[1].cob_id else None
            if layout is None:
                data = bytes([cia402.CW_DISABLE_OPERATION, 0, 0, 0])  # the predefined RPDO1 layout
                cob = cia402.RPDO_BASE[1] + node.id
            else:
                values = [0] * len(layout.objects)
                values[layout.position(cia402.CONTROLWORD)] = cia402.CW_DISABLE_OPERATION
                data, cob = layout.pack(*values), layout.cob_id
            try:
                self.bus.send(can.Message(arbitration_id=cob, data=data, is_extended_id=False))
            except can.CanError:
                pass  # the drives' own watchdogs take them to zero torque

    def stop(self) -> None:
        """The safe state: zero torque and disable operation to every drive, then no more SYNC."""
        if self._stopped:
            return
        self._stopped = True
        self._send_safe_rpdos()
        if self._inline is not None:
            self._inline.pump()
            self._inline.leave_inline()
        if self._sync_task is not None:
            self.network.sync.stop()
            self._sync_task = None
            release_collector()

    def close(self) -> None:
        """stop(), then NMT stop to the drives: the session is over."""
        self.stop()
        if self._started:
            for node in self.nodes:
                try:
                    node.nmt.state = "STOPPED"
                except can.CanError:
                    pass

    def diagnostics(self) -> dict[str, np.ndarray | float]:
        return self._diagnostics() if self._diagnostics is not None else {}

    def events(self) -> list:
        return self._events() if self._events is not None else []

    def __enter__(self) -> "Cia402Master":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- report ---------------------------------------------------------------------------------
    def report(self) -> dict:
        """Bus load, ignored frames and timing of the run so far."""
        periods = max(self._k, 1)
        wall = max(time.monotonic() - self._cyclic_start, 1e-9)
        # lockstep runs as fast as it can: the rate that matters is per simulated second
        span = periods * self.period_s if self.mode == "lockstep" else wall
        load = self.cycle_load
        out = {
            "bus": self.bus_name, "mode": self.mode, "actuation": self.actuation, "periods": self._k,
            "configured_load": {"frames_per_s": load.frames_per_s, "percent_worst_case": load.percent,
                                "bitrate": load.bitrate},
            "measured_load": {"frames_per_s": self._frames / span,
                              "percent_worst_case": 100.0 * self._bits / (span * load.bitrate),
                              "per": "simulated second" if self.mode == "lockstep" else "wall-clock second"},
            "ignored_frames": self.wire.as_dict(),
        }
        if self.mode == "realtime":
            out["timing"] = self.times.summary()
        else:
            n = min(len(self.times.sync), len(self.times.tpdos_in))
            out["timing"] = {"sync_to_tpdos": percentiles_us(np.subtract(self.times.tpdos_in[:n], self.times.sync[:n])),
                             "wall_clock_s": wall, "real_time_factor": periods * self.period_s / wall}
        return out


def format_report(report: dict) -> str:
    """The report as a few human-readable lines."""
    lines = [f"bus {report['bus']}, {report['mode']}, actuation {report['actuation']}, {report['periods']} periods"]
    c, m = report["configured_load"], report["measured_load"]
    lines.append(f"  bus load: configured {c['frames_per_s']:.0f} frames/s = {c['percent_worst_case']:.1f} % of "
                 f"{c['bitrate'] / 1e3:g} kbit/s (worst-case stuffing); measured {m['frames_per_s']:.0f} frames "
                 f"per {m['per']} = {m['percent_worst_case']:.1f} %")
    ignored = {k: v for k, v in report["ignored_frames"].items() if v}
    lines.append(f"  ignored frames: {ignored or 'none'}")
    timing = report["timing"]
    for name, stats in timing.items():
        if isinstance(stats, dict) and stats:
            lines.append(f"  {name.replace('_', ' ')}: p50 {stats['p50_us']:.0f} us, p99 {stats['p99_us']:.0f} us, "
                         f"max {stats['max_us']:.0f} us")
    if "deadline_misses" in timing:
        lines.append(f"  deadline misses: {timing['deadline_misses']}")
    if "real_time_factor" in timing:
        lines.append(f"  {timing['real_time_factor']:.1f}x real time ({timing['wall_clock_s']:.2f} s wall clock)")
    return "\n".join(lines)
