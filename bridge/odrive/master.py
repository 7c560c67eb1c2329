"""Controller side: the bus master, a HardwareInterface over ODrive axes (CANSimple, firmware 0.6).

start() clears every axis' errors (a start is a reset), sets TORQUE_CONTROL with PASSTHROUGH input
(Set_Controller_Mode) and requests CLOSED_LOOP_CONTROL (Set_Axis_State), then waits until every
axis' heartbeat reports closed loop without error. read() serves one period: it requests every
joint's Get_Encoder_Estimates by a remote frame (the time base: lockstep at once, real time at
t0 + k dt of the wall clock) and waits for the replies; write(tau) sends Set_Input_Torque, the
float32 motor torque within the torque limit (the scenario's and the drive file's: the master
clamps, so no command over it reaches the wire; the drive clamps again to its own). stop(): zero
torque and IDLE to every axis.

Faults end the run in the safe state (a SafeStop naming the joint): a reply missing past
reply_timeout_ms, a heartbeat lost or reporting an axis error or a state other than closed loop,
an implausible estimate (non-finite, beyond the joint's position or velocity limit, or a position
step the velocities do not explain), a non-finite torque (it never reaches the wire). Frames no
handler takes are counted (bridge.wire) and ignored."""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import can
import numpy as np

from bridge.busload import check_bus_load, cycle_load
from bridge.odrive import cansimple as cs
from bridge.odrive.checks import EstimateChecks
from bridge.odrive.codec import OdriveCodec
from bridge.odrive.config import OdriveConfig
from bridge.protocols import CyclicStart, DriveSetupError, PlantSideViews
from bridge.statistics import BusTraffic, bus_report
from bridge.timing import MODES, CycleTimes, Mode, PeriodError, period_us, release_collector
from bridge.wire import SentFrames, WireCounters
from core.hardware import JointSample, SafeStop, check_torque


def cycle_frame_lengths(config: OdriveConfig) -> list[int]:
    """Per joint and period: the remote request (no data field), the 8-byte estimates, the 8-byte
    Set_Input_Torque. Heartbeats (8 bytes every heartbeat_msg_rate_ms per axis) are not per period."""
    n = len(config.joints)
    return [0] * n + [cs.LENGTHS[cs.GET_ENCODER_ESTIMATES]] * n + [cs.LENGTHS[cs.SET_INPUT_TORQUE]] * n


def _frame(node_id: int, cmd: int, data: bytes = b"", remote: bool = False) -> can.Message:
    msg = can.Message(arbitration_id=cs.arbitration_id(node_id, cmd), is_extended_id=False, is_remote_frame=remote,
                      data=None if remote else data, dlc=cs.LENGTHS[cmd] if remote else len(data))
    if not remote:
        msg.data = bytes(data)  # bytes, not the bytearray Message makes: cheaper to copy on `virtual`
    return msg


class OdriveMaster(CyclicStart, PlantSideViews, EstimateChecks):
    """HardwareInterface over a CAN bus of ODrive axes. One instance per bus; start() may follow stop().

    diagnostics, events: the plant side's, where it is in this process (the virtual drives); None
    with real drives."""

    def __init__(self, bus: can.BusABC, config: OdriveConfig, period_s: float, actuation: str = "immediate",
                 mode: Mode = "lockstep", torque_limit_nm=(), diagnostics: Callable[[], dict] | None = None,
                 events: Callable[[], list] | None = None, startup_timeout_s: float = 10.0, bus_name: str = ""):
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        if actuation != "immediate":
            raise ValueError(f"ODrive applies Input_Torque at once (passthrough): actuation must be 'immediate', "
                             f"got {actuation!r}")
        if period_us(period_s) != config.timing.period_us:
            raise PeriodError(f"{config.path}: timing.period_us is {config.timing.period_us}, the scenario's period "
                              f"is {period_s * 1e6:g} us: CANSimple carries no period, both sides must agree")
        self.bus, self.config, self.period_s, self.actuation, self.mode = bus, config, period_s, actuation, mode
        self.bus_name = bus_name or getattr(bus, "channel_info", "bus")
        self.n_joints = len(config.joints)
        self.codec = OdriveCodec(config.joints, torque_limit_nm)
        self.cycle_load = cycle_load(cycle_frame_lengths(config), period_s, config.bitrate,
                                     fd=config.fd, data_bitrate=config.data_bitrate)
        check_bus_load(self.cycle_load, config.max_bus_load_percent, f"{config.path}")
        self._diagnostics, self._events = diagnostics, events
        self.startup_timeout_s = startup_timeout_s
        nodes = config.node_ids
        self._requests = [_frame(n, cs.GET_ENCODER_ESTIMATES, remote=True) for n in nodes]
        self._torque_msgs = [_frame(n, cs.SET_INPUT_TORQUE, bytes(8)) for n in nodes]
        self._estimate_index = {cs.arbitration_id(n, cs.GET_ENCODER_ESTIMATES): j for j, n in enumerate(nodes)}
        self._heartbeat_index = {cs.arbitration_id(n, cs.HEARTBEAT): j for j, n in enumerate(nodes)}
        self._sent = SentFrames()  # to tell an echo of our frames from a forged one
        self._sent_torques = [self._sent.queue(msg.arbitration_id) for msg in self._torque_msgs]
        self._own_ids = frozenset(cs.arbitration_id(n, cmd) for n in nodes for cmd in (
            cs.SET_AXIS_STATE, cs.SET_CONTROLLER_MODE, cs.SET_INPUT_TORQUE, cs.CLEAR_ERRORS))
        self._nodes = set(nodes)
        self._heartbeat_timeout_s = config.timing.heartbeat_timeout_ms / 1e3
        self._reply_timeout_s = config.timing.reply_timeout_ms / 1e3
        self._stopped = True
        self._started = False
        self._reset_run_state()

    def _reset_run_state(self) -> None:
        self._k = 0
        self.wire = WireCounters()
        self.times = CycleTimes(self.period_s)
        self.traffic = BusTraffic()
        self.clamped_commands = 0
        self._cyclic_start = self._due = time.monotonic()
        n = self.n_joints
        self._turns, self._turns_s = [0.0] * n, [0.0] * n
        self._axis_error, self._axis_state = [0] * n, [cs.AXIS_STATE_UNDEFINED] * n
        self._heartbeat_at = [-math.inf] * n  # monotonic s of each axis' last heartbeat
        self._applied_wire: list[float] | None = None
        self._reset_checks()

    def _who(self, j: int) -> str:
        return f"joint {self.config.joints[j].name!r} (node {self.config.joints[j].node_id})"

    def _t(self) -> float:
        return self._k * self.period_s  # never accumulated: t_k = k dt (t0 = 0)

    # --- start-up -------------------------------------------------------------------------------
    def start_up(self, t0: float) -> None:
        if t0 != 0.0:
            raise ValueError(f"ODrive CANSimple carries no time: the virtual drives start the plant at t = 0, got t0 = {t0!r}")
        self.stop()
        self._reset_run_state()
        try:
            self._wait_for_heartbeats(lambda j: True, "send a heartbeat: is the drive there?")
            for j, node in enumerate(self.config.node_ids):
                self._send(_frame(node, cs.CLEAR_ERRORS, cs.CLEAR_ERRORS_PAYLOAD.pack(0)))
                self._send(_frame(node, cs.SET_CONTROLLER_MODE, cs.SET_CONTROLLER_MODE_PAYLOAD.pack(
                    cs.CONTROL_MODE_TORQUE_CONTROL, cs.INPUT_MODE_PASSTHROUGH)))
                self._send(_frame(node, cs.SET_INPUT_TORQUE, cs.SET_INPUT_TORQUE_PAYLOAD.pack(0.0)))
                self._send(_frame(node, cs.SET_AXIS_STATE, cs.SET_AXIS_STATE_PAYLOAD.pack(cs.AXIS_STATE_CLOSED_LOOP_CONTROL)))
            self._wait_for_heartbeats(self._closed_loop, "report CLOSED_LOOP_CONTROL without error")
        except (DriveSetupError, SafeStop, can.CanError) as error:
            self._send_safe(best_effort=True)
            if isinstance(error, DriveSetupError):
                raise
            raise DriveSetupError(f"bringing up the drives on {self.bus_name} failed: {error}") from None
        self._stopped = False
        self._started = True

    def start_cyclic(self, epoch: float) -> None:
        self._cyclic_start = self._due = epoch  # real time: when the first period's requests are due

    def _closed_loop(self, j: int) -> bool:
        return self._axis_state[j] == cs.AXIS_STATE_CLOSED_LOOP_CONTROL and self._axis_error[j] == cs.ERROR_NONE

    def _wait_for_heartbeats(self, good: Callable[[int], bool], what: str) -> None:
        """Until every axis' heartbeat since now is good(j), within the start-up time-out; an axis still
        not good then is named with its last heartbeat. No refusal is judged sooner: a heartbeat cannot
        tell whether the drive has taken the commands yet (a drive that is slow to take them, as on a
        loaded machine, QEMU TCG: over 1 s, reports IDLE meanwhile, as a refusing one does)."""
        since = time.monotonic()
        deadline = since + self.startup_timeout_s
        pending = set(range(self.n_joints))
        while pending:
            now = time.monotonic()
            if now > deadline:
                j = min(pending)
                raise DriveSetupError(f"{self._who(j)} did not {what} within {self.startup_timeout_s:g} s on "
                                      f"{self.bus_name}{self._axis_text(j)}")
            msg = self.bus.recv(min(0.05, deadline - now))
            if msg is None:
                continue
            j = self._other(msg)
            if j is not None and j in pending and self._heartbeat_at[j] >= since and good(j):
                pending.discard(j)

    def _axis_text(self, j: int) -> str:
        if self._heartbeat_at[j] == -math.inf:
            return " (no heartbeat)"
        return f" (heartbeat: {cs.state_text(self._axis_state[j])}, axis error {cs.error_text(self._axis_error[j])})"

    # --- the cycle ------------------------------------------------------------------------------
    def read(self) -> JointSample:
        if self._stopped:
            raise SafeStop("the bus master is stopped (start() first)")
        if self.mode == "realtime":
            late_s = time.monotonic() - self._due
            if late_s > self.period_s:
                # the master stalled: the schedule resumes from now, the slots lost counted as
                # skipped; the virtual drives step one period per request, so simulated time lags
                # the wall clock by the stall (a real ODrive holds its last torque meanwhile)
                self.times.skipped_cycles += int(late_s / self.period_s)
                self._due = time.monotonic()
            self._wait_until(self._due)
            self._due += self.period_s
        self._drain()
        sent = time.time()
        for msg in self._requests:
            self._send(msg)
        self.times.sync.append(sent)
        if self.mode == "realtime":
            self.times.sync_seen.append(sent)
        self._collect()
        t = self._t()
        self._check_heartbeats(t)
        q, qdot = self.codec.state_from_wire(self._turns, self._turns_s)
        self._check_estimates(t, q, qdot)
        return JointSample(t, q, qdot)

    def _wait_until(self, due: float) -> None:
        """Real time: the heartbeats meanwhile, then the period's start (monotonic s)."""
        while (left := due - time.monotonic()) > 0:
            msg = self.bus.recv(left)
            if msg is not None:
                self._other(msg)

    def _drain(self) -> None:
        """Frames that came before this period's requests: heartbeats taken, estimates among them
        stale (or forged), counted and never taken for this period's replies."""
        while (msg := self.bus.recv(0.0)) is not None:
            self._other(msg)

    def _collect(self) -> None:
        """Every joint's Get_Encoder_Estimates reply within reply_timeout_ms (wall clock)."""
        pending = set(range(self.n_joints))
        deadline = time.monotonic() + self._reply_timeout_s
        recv, index, count, unpack = self.bus.recv, self._estimate_index, self.traffic.count, cs.ENCODER_ESTIMATES_PAYLOAD.unpack
        while pending:
            msg = recv(0.0)  # in lockstep on the synchronous bus the replies are queued already
            if msg is None:
                msg = recv(max(0.0, min(0.05, deadline - time.monotonic())))
                if msg is None:
                    if time.monotonic() >= deadline:
                        missing = ", ".join(self._who(j) for j in sorted(pending))
                        raise SafeStop(f"t = {self._t():.6f} s: no Get_Encoder_Estimates reply from {missing} "
                                       f"within {self._reply_timeout_s * 1e3:g} ms of the request")
                    self._check_heartbeats(self._t())
                    continue
            j = index.get(msg.arbitration_id)
            if j is None or msg.is_remote_frame or msg.is_extended_id or msg.is_error_frame or msg.is_fd:
                self._other(msg)
                continue
            count(msg.dlc)
            if msg.dlc != 8:
                self.wire.wrong_length += 1
                continue
            if j not in pending:
                self.wire.malformed += 1  # a second reply in one period: not the drive's answer to this request
                continue
            self._turns[j], self._turns_s[j] = unpack(msg.data)
            pending.discard(j)
        self.times.tpdos_in.append(time.time())

    def _other(self, msg: can.Message) -> int | None:
        """A frame outside the replies: heartbeats kept (the joint returned), the rest counted."""
        if msg.is_extended_id or msg.is_error_frame or msg.is_fd:
            self.wire.unsupported_frame += 1
            return None
        self.traffic.count(0 if msg.is_remote_frame else msg.dlc)
        cob = msg.arbitration_id
        if msg.is_remote_frame:
            if cob in self._estimate_index:  # our own request coming back (receive-own, udp_multicast)
                self.wire.own_echo += 1
                self.traffic.uncount(0)
            else:
                self.wire.unsupported_frame += 1
            return None
        if cob in self._own_ids:
            if self._sent.is_echo(cob, msg.data):  # our own frame back (receive-own, udp_multicast)
                self.wire.own_echo += 1
                self.traffic.uncount(msg.dlc)
            else:
                self.wire.forged_own_id += 1  # a command this master did not send: another master or a forger
            return None
        j = self._heartbeat_index.get(cob)
        if j is not None:
            if msg.dlc != 8:
                self.wire.wrong_length += 1
                return None
            self._axis_error[j], self._axis_state[j], _, _ = cs.HEARTBEAT_PAYLOAD.unpack(msg.data)
            self._heartbeat_at[j] = time.monotonic()
            return j
        if cob in self._estimate_index:
            self.wire.malformed += 1  # estimates outside a period's exchange: stale or forged
        elif cs.split_id(cob)[0] in self._nodes:
            self.wire.unknown_id += 1
        else:
            self.wire.unexpected_node += 1
        return None

    def write(self, tau: np.ndarray) -> None:
        values = tau.tolist() if isinstance(tau, np.ndarray) else [float(x) for x in tau]
        if not all(map(math.isfinite, values)):
            check_torque(np.asarray(values), self._t())  # raises: a non-finite torque never reaches the wire
        wire, clamped = self.codec.limit_torque(self.codec.torque_to_wire(values))
        self.clamped_commands += any(clamped)
        pack = cs.SET_INPUT_TORQUE_PAYLOAD.pack
        for msg, sent, value in zip(self._torque_msgs, self._sent_torques, wire):
            msg.data = data = pack(value)
            sent.append(data)  # _send's record, the queue looked up once
            self._send_recorded(msg)
        self._applied_wire = wire
        self.times.rpdos_out.append(time.time())
        self._k += 1

    def applied(self) -> np.ndarray | None:
        """The joint torques (N m) the axes apply for the period just written: what went on the wire,
        within the drive's clamp (the master's is no looser); None before the first write."""
        return None if self._applied_wire is None else self.codec.torque_from_wire(self._applied_wire)

    def _send(self, msg: can.Message) -> None:
        self._sent.record(msg.arbitration_id, msg.data)  # before the send: an echo cannot come back sooner
        self._send_recorded(msg)

    def _send_recorded(self, msg: can.Message) -> None:
        try:
            self.bus.send(msg)
        except can.CanError as error:
            raise SafeStop(f"t = {self._t():.6f} s: cannot send on {self.bus_name}: {error}") from None
        self.traffic.count(0 if msg.is_remote_frame else msg.dlc)

    # --- safe state and the end ------------------------------------------------------------------
    def _send_safe(self, best_effort: bool = False) -> None:
        """Zero torque, then IDLE, to every axis."""
        for node in self.config.node_ids:
            for msg in (_frame(node, cs.SET_INPUT_TORQUE, cs.SET_INPUT_TORQUE_PAYLOAD.pack(0.0)),
                        _frame(node, cs.SET_AXIS_STATE, cs.SET_AXIS_STATE_PAYLOAD.pack(cs.AXIS_STATE_IDLE))):
                self._sent.record(msg.arbitration_id, msg.data)
                try:
                    self.bus.send(msg)
                except can.CanError:
                    pass  # the axes' own watchdogs take them to IDLE

    def stop(self) -> None:
        """The safe state: zero torque and IDLE to every axis."""
        if self._stopped:
            return
        self._stopped = True
        self._send_safe()
        release_collector()

    def close(self) -> None:
        self.stop()

    def __enter__(self) -> "OdriveMaster":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def report(self) -> dict:
        return bus_report(self.bus_name, self.mode, self.actuation, self._k, self.period_s, self.cycle_load,
                          self.traffic, self.wire, self.times, time.monotonic() - self._cyclic_start)
