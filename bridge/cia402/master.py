"""Controller side: the bus master, a HardwareInterface over CiA 402 drives in cyclic synchronous torque.

start() (start_up, then start_cyclic: bridge.protocols.CyclicStart) brings the drives up with canopen (SDO configuration: mode 10, cycle period 0x1006, max
torque, PDO maps, heartbeat producer; NMT start; the enable sequence, with fault reset first if a
drive is in fault). read() serves one SYNC period: in lockstep it sends the SYNC itself and waits
for every joint's TPDOs; in real time the SYNC comes from a periodic send task (the kernel's BCM
on socketcan) and read() serves the newest complete period. write(tau) sends the RPDOs (controlword
"enable operation" + target torque per mille, clamped to max torque 0x6072 and counted); applied()
is the torque the drives apply from them.

Faults end the run in the safe state: a SafeStop with a clear message when a joint's TPDOs are
missing past their timeout, a heartbeat is lost or reports a state other than OPERATIONAL, a drive
reports a fault or leaves operation enabled, its event-driven status TPDO (the drive file's [pdo]
status = "on_change") stops coming (event_status), or the torque is not finite (it never reaches
the wire). run_loop then calls stop(): zero torque and "disable operation" to every drive.

Forged or corrupted frames (CAN has no authentication) stop the run rather than feed it: TPDO
values a joint cannot have (bridge.cia402.plausibility), a second TPDO of a joint in a period, a
SYNC, RPDO or SDO write this master did not send (cyclic: its SYNCs carry the 0x1019 counter).
Other unexpected frames are counted (bridge.wire) and ignored; every frame received is counted
once (report()["frames_received"]). On socketcan the kernel lets through only the ids it uses.

In parts, one job each: start-up and enable (startup), the cyclic exchange in lockstep and in real
time (cyclic), the event-driven status TPDOs (event_status), the watchdogs (watchdogs), the report
(bridge.statistics); this module holds the
life cycle (start, read, write, stop), the hot path's tables and the safe state."""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import can
import canopen
import numpy as np
from canopen.network import MessageListener
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from bridge.bus import filter_to_ids
from bridge.busload import CycleLoad, check_bus_load, cycle_load
from bridge.cia402 import cob_ids
from bridge.cia402 import profile as cia402
from bridge.cia402.codec import Cia402Codec
from bridge.cia402.config import Cia402Config as DriveConfig, object_dictionary
from bridge.cia402.cyclic import ECHOES_KEPT, CyclicExchange, sync_frames
from bridge.cia402.event_status import EventStatus
from bridge.cia402.pdo import PdoLayout, cycle_frame_lengths
from bridge.cia402.plausibility import Plausibility
from bridge.cia402.startup import Cia402Startup
from bridge.cia402.watchdogs import Watchdogs
from bridge.lockstep import LockstepBus
from bridge.protocols import CyclicStart, DriveSetupError, PlantSideViews
from bridge.statistics import BusTraffic, bus_report
from bridge.timing import MODES, CycleTimes, Mode, period_us, release_collector
from bridge.wire import WireCounters
from core.hardware import JointSample, SafeStop, check_torque


@contextmanager
def _notifying(bus: can.BusABC, listener: can.Listener) -> Iterator[None]:
    notifier = can.Notifier(bus, [listener], timeout=0.002)
    try:
        yield
    finally:
        notifier.stop(2.0)


class Cia402Master(CyclicStart, PlantSideViews, Cia402Startup, CyclicExchange, EventStatus, Watchdogs):
    """HardwareInterface over a CAN bus. One instance per bus; start() may be called again after stop().

    diagnostics: where the plant side's true state comes from when it is in this process (the
    virtual drives), for traces; None: no diagnostics, as with real drives. events: likewise, the
    plant side's events (core.events.Event) since the last call; None: none, as with real drives."""

    def __init__(self, bus: can.BusABC, config: DriveConfig, period_s: float, actuation: str = "immediate",
                 mode: Mode = "lockstep", torque_limit_nm=(), diagnostics: Callable[[], dict] | None = None,
                 events: Callable[[], list] | None = None,
                 startup_timeout_s: float = 10.0, bus_name: str = ""):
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
            node = self.network.add_node(joint.node_id, object_dictionary(config.eds_path, joint.node_id))
            node.sdo.RESPONSE_TIMEOUT = config.timing.sdo_timeout_ms / 1e3
            self.nodes.append(node)
        self.cycle_load: CycleLoad = cycle_load(cycle_frame_lengths(config, self.nodes[0].object_dictionary), period_s, config.bitrate,
                                                fd=config.fd, data_bitrate=config.data_bitrate)
        check_bus_load(self.cycle_load, config.max_bus_load_percent, f"{config.path}")
        self._diagnostics = diagnostics
        self._events = events
        self.startup_timeout_s = startup_timeout_s
        self._heartbeat_state = [None] * self.n_joints  # NMT state in the last heartbeat
        self._reported_operational = [False] * self.n_joints  # since the NMT start of this run
        for j, node in enumerate(self.nodes):
            node.nmt.add_heartbeat_callback(lambda state, j=j: self._on_heartbeat(j, state))
        self._sync_msgs = sync_frames()
        self._plausibility = Plausibility(config.joints, period_s)
        # a pause of this thread longer than this could alone make a live drive's heartbeat look lost
        self._hb_slack_s = (config.timing.heartbeat_timeout_ms - config.timing.heartbeat_producer_ms) / 1e3
        self.kernel_filters = None  # the ids the bus lets through, where it filters in the kernel (socketcan)
        self._rpdo_msgs = [can.Message(arbitration_id=node.id + cob_ids.RPDO_BASE[1], data=bytes(4),
                                       is_extended_id=False) for node in self.nodes]
        self._started = False
        self._stopped = True
        self._sync_task = None
        self._reset_run_state(0.0)

    def _reset_run_state(self, t0: float) -> None:
        self._t0, self._k = t0, 0
        self.wire = WireCounters()
        self.times = CycleTimes(self.period_s)
        self.traffic = BusTraffic()
        # periods whose torque command the master clamped to max torque (write), or whose TPDOs had a
        # drive's "internal limit active" (statusword bit 11: a drive clamped the period before's on its own)
        self.clamped_commands = 0
        # every frame received is counted once: handled here, or ignored (self.wire), or rejected:
        # it stopped the run (a second TPDO in a period, a SYNC or command not this master's)
        self.frames_handled = dict.fromkeys(("tpdo", "sync", "heartbeat", "emcy")
                                            + (("event_tpdo",) if self.config.pdo.on_change else ()), 0)
        self.rejected_frames = dict.fromkeys(("extra_tpdo", "foreign_sync", "foreign_command"), 0)
        self.implausible_periods = 0  # periods whose TPDO values failed bridge.cia402.plausibility
        self.master_stalls = 0  # heartbeat checks after this thread had not run for longer than their slack
        self._plausibility.reset()
        self._applied = self._pending = np.zeros(self.n_joints)  # N m: applied, and sent for the next SYNC
        self._cyclic_start = time.monotonic()
        self._tpdo_seen: dict[int, float] = {}  # real time: cob_id -> when it last came (monotonic)
        self._status_values: dict[int, tuple] = {}  # event_status: none until the cyclic exchange starts
        self._status_seen: dict[int, float] = {}
        self._status_allowed_periods: int | None = None
        self._statusword = [0] * self.n_joints
        self._enabled_statusword = [0] * self.n_joints  # read over SDO by the enable sequence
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
    def start_up(self, t0: float) -> None:
        self.stop()
        self._reset_run_state(t0)
        listener = MessageListener(self.network)
        if isinstance(self.bus, LockstepBus):  # canopen gets the drives' answers inside the request's send
            receiving = self.bus.listening(listener.on_message_received)
        else:  # a Notifier thread, with a short poll: stopping it waits for one
            receiving = _notifying(self.bus, listener)
        with receiving:
            self._start_up(t0)
        self._build_tables()
        self.kernel_filters = filter_to_ids(self.bus, self._wanted_ids)
        self._stopped = False
        self._started = True

    def start_cyclic(self, epoch: float) -> None:
        self._cyclic_start = epoch  # every clock of the cyclic exchange from here on
        self._hb_reference = self._hb_checked = time.time()
        self._start_event_tpdos()
        if self.mode == "realtime":
            # the first TPDOs get half a second (the SYNC task and the drives start up)
            first = time.monotonic() + max(0.0, 0.5 - self.config.timing.tpdo_missing_periods * self.period_s)
            self._tpdo_seen = dict.fromkeys(self._expected, first)
            self._start_sync_task()

    def _start_up(self, t0: float) -> None:
        """Every drive found, configured, started and enabled over SDO and NMT (canopen receiving)."""
        try:
            deadline = time.monotonic() + self.startup_timeout_s
            for j, node in enumerate(self.nodes):
                self._wait_for_drive(j, node, deadline)
            for node in self.nodes:
                node.nmt.state = "PRE-OPERATIONAL"
            for j, node in enumerate(self.nodes):
                self._configure(j, node, t0)
                self._configure_sync_counter(node)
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

    def _build_tables(self) -> None:
        """The hot path's layouts, from the PDO maps canopen configured."""
        self._tpdo_table = {}  # cob_id -> (joint, layout): the TPDOs of every SYNC
        self._event_tpdos = {}  # cob_id -> (joint, layout): the event-driven ones (status = "on_change")
        self._pick_state = []  # per joint, flat: (cob, index in its TPDO) of position, velocity, statusword
        for j, node in enumerate(self.nodes):
            where = {}
            for number in cia402.tpdo_layout(self.config.pdo.on_change):
                layout = PdoLayout(node.tpdo[number])
                event = node.tpdo[number].trans_type in cia402.EVENT_TRANSMISSIONS
                (self._event_tpdos if event else self._tpdo_table)[layout.cob_id] = (j, layout)
                for index, _ in layout.objects:
                    where[index] = (layout.cob_id, layout.position(index))
            self._pick_state.append(sum((where[i] for i in (cia402.POSITION_ACTUAL, cia402.VELOCITY_ACTUAL,
                                                            cia402.STATUSWORD)), ()))
        # the lockstep hot path's: cob_id -> (length, unpack)
        self._tpdo_unpack = {cob: (layout.length, layout.unpack) for cob, (_, layout) in self._tpdo_table.items()}
        self._n_tpdos = len(self._tpdo_table)
        self._tpdo_timeout_s = self.config.timing.tpdo_timeout_ms / 1e3
        self._rpdo_layouts = []
        self._rpdo_frames = []  # per joint: (pack, the values with the controlword set, where the torque goes, frame)...
        for j, node in enumerate(self.nodes):
            layout = PdoLayout(node.rpdo[1])
            cw_at, tau_at = layout.position(cia402.CONTROLWORD), layout.position(cia402.TARGET_TORQUE)
            self._rpdo_layouts.append((layout, cw_at, tau_at))
            values = [0] * len(layout.objects)
            values[cw_at] = cia402.CW_ENABLE_OPERATION
            msg = self._rpdo_msgs[j]
            msg.arbitration_id, msg.dlc = layout.cob_id, layout.length
            self._rpdo_frames.append((layout.pack, values, tau_at, msg))
        self._heartbeat_ids = {cob_ids.HEARTBEAT_BASE + node.id for node in self.nodes}
        self._emcy_ids = {cob_ids.EMCY_BASE + node.id for node in self.nodes}
        self._own_ids = frozenset({cob_ids.NMT_ID, cob_ids.SYNC_ID} | {layout.cob_id for layout, _, _ in self._rpdo_layouts}
                                  | {cob_ids.SDO_RX_BASE + node.id for node in self.nodes})
        self._node_ids = {node.id for node in self.nodes}
        self._expected = frozenset(self._tpdo_table)
        self._unechoed = {cob: deque(maxlen=ECHOES_KEPT) for cob in self._own_ids}  # data of the last frames sent
        # ...and the data of its last frames sent (write()'s tables, looked up once)
        self._rpdo_frames = [(*frame, self._unechoed[frame[3].arbitration_id]) for frame in self._rpdo_frames]
        self._answered = dict.fromkeys(self._expected, 0)  # real time: TPDOs per cob_id since the first SYNC
        self._rpdo_lengths = {layout.cob_id: layout.length for layout, _, _ in self._rpdo_layouts}
        # what this master takes (its own ids too: what comes on them is an echo or forged)
        self._wanted_ids = (self._own_ids | self._expected | set(self._event_tpdos) | self._heartbeat_ids
                            | self._emcy_ids | {cob_ids.SDO_TX_BASE + node.id for node in self.nodes})

    # --- the cycle ------------------------------------------------------------------------------
    def _t(self) -> float:
        return self._t0 + self._k * self.period_s  # never accumulated: t_k = t0 + k dt

    def read(self) -> JointSample:
        if self._stopped:
            raise SafeStop("the bus master is stopped (start() first)")
        if self.mode == "lockstep":
            self._lockstep_sync()
            self._collect_lockstep()
        else:
            self._collect_realtime()
        t = self._t0 + self._k * self.period_s  # _t()
        self._check_drives(t)
        q, qdot = self.codec.state_from_wire(self._counts, self._units)
        return JointSample(t, q, qdot)

    def write(self, tau: np.ndarray) -> None:
        values = tau.tolist() if isinstance(tau, np.ndarray) else [float(x) for x in tau]
        if not all(map(math.isfinite, values)):
            check_torque(np.asarray(values), self._t())  # raises: a non-finite torque never reaches the wire
        # the master's own clamp to max torque 0x6072 as it configured it (the scenario's limit within
        # the drive file's): no target over the limit goes on the wire, whatever a drive would do with it
        wire, clamped = self.codec.command_to_wire(values)
        if clamped:
            self.clamped_commands += 1
        send, sent = self.bus.send, self.traffic.sent_by_length
        try:
            for (pack, fields, tau_at, msg, unechoed), target in zip(self._rpdo_frames, wire):
                fields[tau_at] = target  # the rest as built: controlword "enable operation"
                msg.data = data = pack(*fields)  # bytes: the virtual bus deep-copies bytearrays slowly
                send(msg)  # _send, its tables looked up once
                sent[msg.dlc] += 1
                unechoed.append(data)
        except can.CanError as error:
            self._send_failed(error)
        self.times.rpdos_out.append(time.time())
        # what the drives apply from these targets (bridge.cia402.drive): over this period, or from the next SYNC on
        commanded = self.codec.torque_from_wire(wire)
        if self.actuation == "immediate":
            self._applied = commanded
        else:
            self._applied, self._pending = self._pending, commanded
        if self.mode == "lockstep":
            self._k += 1

    def applied(self) -> np.ndarray:
        """The torques (N m) the drives apply over the period just written, from the targets on the wire
        (in real time: if the RPDOs reach the drives before the next SYNC; a late period is a deadline miss)."""
        return self._applied

    def _send(self, msg: can.Message) -> None:
        try:
            self.bus.send(msg)
        except can.CanError as error:
            self._send_failed(error)
        self.traffic.sent_by_length[msg.dlc] += 1
        self._unechoed[msg.arbitration_id].append(msg.data)

    def _send_failed(self, error: can.CanError):
        raise SafeStop(f"t = {self._t():.6f} s: cannot send on {self.bus_name}: {error}") from None

    # --- safe state and the end ------------------------------------------------------------------
    def _send_safe_rpdos(self) -> None:
        """Zero torque and "disable operation" (-> switched on) to every drive; best effort."""
        for j, node in enumerate(self.nodes):
            layout = PdoLayout(node.rpdo[1]) if node.rpdo[1].cob_id else None
            if layout is None:
                data = bytes([cia402.CW_DISABLE_OPERATION, 0, 0, 0])  # the predefined RPDO1 layout
                cob = cob_ids.RPDO_BASE[1] + node.id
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
        if self._sync_task is not None:
            self._sync_task.stop()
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

    def __enter__(self) -> "Cia402Master":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- report ---------------------------------------------------------------------------------
    def report(self) -> dict:
        """Bus load, ignored frames and timing of the run so far (bridge.statistics)."""
        report = bus_report(self.bus_name, self.mode, self.actuation, self._k, self.period_s, self.cycle_load,
                            self.traffic, self.wire, self.times, time.monotonic() - self._cyclic_start)
        report["frames_received"] = {"total": self.traffic.received, "handled": dict(self.frames_handled),
                                     "ignored": self.wire.ignored, "own_echo": self.wire.own_echo,
                                     "rejected": dict(self.rejected_frames)}
        report["implausible_periods"] = self.implausible_periods
        report["master_stalls"] = self.master_stalls
        report["kernel_filters"] = self.kernel_filters
        return report
