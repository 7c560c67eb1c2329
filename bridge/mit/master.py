"""Controller side: the bus master over MIT-mode drives, a core.hardware.HardwareInterface.

start() sends "enter motor mode" to every drive and takes each one's reply as the state at t0.
write(tau) sends one command per joint: the controller's torque as feed-forward tau_ff with
kp = kd = 0 (or the drive file's impedance), clamped first to min(the scenario's torque limit,
T_MAX) in field integers, so no larger torque is ever on the wire. read() takes every joint's
reply to the commands of the period before: that joint's state. There is no SYNC: the time base is
the master's. In lockstep it sends as soon as the controller has computed; in real time read()
holds each period until its wall-clock tick (k dt after start), and the commands go out when the
controller has computed; a master behind by whole periods lets its clock slip by them (reported as
skipped periods) rather than send a burst.

Safe stop (SafeStop, with a message naming the joint): a reply missing past reply_timeout_ms (a
silent drive, or one that faulted), a position or velocity at its field's end (out of range: the
drive saturates it), a position jump the velocity and the period cannot explain (beyond the drive
file's max_jump_rad), a non-finite torque (it never reaches the wire). stop() is "exit motor mode"
to every drive: no torque. Frames nobody expects are counted (bridge.wire) and ignored: unknown ids,
wrong lengths, replies from an id the master does not have, replies nobody asked for."""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import can
import numpy as np

from bridge.busload import CycleLoad, check_bus_load, cycle_load
from bridge.drive_config import DriveConfigError
from bridge.mit.codec import (ENTER_MOTOR_MODE, EXIT_MOTOR_MODE, P_BITS, REPLY_LENGTH, V_BITS, MitCodec,
                              cycle_frame_lengths, pack_command)
from bridge.mit.config import MitConfig
from bridge.protocols import CyclicStart, DriveSetupError, PlantSideViews
from bridge.statistics import BusTraffic, bus_report
from bridge.timing import MODES, CycleTimes, Mode, period_us, release_collector
from bridge.wire import SentFrames, WireCounters, is_unsupported
from core.hardware import JointSample, SafeStop, check_torque

P_TOP, V_TOP = (1 << P_BITS) - 1, (1 << V_BITS) - 1
ENTER_RETRY_S = 1.0  # start-up: "enter motor mode" again to a drive that has not answered (s)


class MitMaster(CyclicStart, PlantSideViews):
    """HardwareInterface over one bus of MIT-mode drives; start() may be called again after stop().

    diagnostics, events: the plant side's, where it is in this process (the virtual drives); None
    with real drives."""

    def __init__(self, bus: can.BusABC, config: MitConfig, period_s: float, actuation: str = "immediate",
                 mode: Mode = "lockstep", torque_limit_nm=(), diagnostics: Callable[[], dict] | None = None,
                 events: Callable[[], list] | None = None, startup_timeout_s: float = 10.0, bus_name: str = ""):
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        if actuation != "immediate":
            raise ValueError(f"MIT-mode drives apply a command's torque when it arrives: actuation must be "
                             f"'immediate', got {actuation!r}")
        period_us(period_s)
        if period_s != config.simulation.period_s:
            raise DriveConfigError(config.path, "simulation.period_s",
                                   f"is {config.simulation.period_s:g} s, the scenario's period is {period_s:g} s "
                                   "(the virtual drives step one such period per command)")
        self.bus, self.config, self.period_s, self.actuation, self.mode = bus, config, period_s, actuation, mode
        self.bus_name = bus_name or getattr(bus, "channel_info", "bus")
        self.n_joints = n = len(config.joints)
        self.codec = MitCodec(config.joints, torque_limit_nm)
        self.cycle_load: CycleLoad = cycle_load(cycle_frame_lengths(n), period_s, config.bitrate,
                                                fd=config.fd, data_bitrate=config.data_bitrate)
        check_bus_load(self.cycle_load, config.max_bus_load_percent, f"{config.path}")
        self.startup_timeout_s = startup_timeout_s
        self._diagnostics, self._events = diagnostics, events
        self._index = {j.can_id: i for i, j in enumerate(config.joints)}
        self._command_ids = frozenset(self._index)
        self._sent = SentFrames()  # to tell an echo of a command from a forged one
        # per joint, the command's constant part: position and velocity targets, kp, kd (bytes 0-5, the
        # upper half of byte 6 with kd's low bits)
        self._prefix = []
        for joint in config.joints:
            p, v, kp, kd = self.codec.impedance_fields(joint)
            head = pack_command(p, v, kp, kd, 0)
            self._prefix.append((head[:6], head[6]))
        self._msgs = [can.Message(arbitration_id=j.can_id, is_extended_id=False, data=bytes(8)) for j in config.joints]
        self._sent_commands = [self._sent.queue(j.can_id) for j in config.joints]
        self._reply_timeout_s = config.timing.reply_timeout_ms / 1e3
        self._slack = [config.plausibility.max_jump_rad + 2 * self.codec.position_step(j)
                       + period_s * self.codec.velocity_step(j) for j in range(n)]
        self._stopped = True
        self._reset_run_state()

    def _reset_run_state(self) -> None:
        n = self.n_joints
        self._k = 0
        self.wire = WireCounters()
        self.times = CycleTimes(self.period_s)
        self.traffic = BusTraffic()
        self.clamped_commands = 0  # periods in which the master clamped a joint's torque to the limit
        self._positions, self._velocities = [0] * n, [0] * n  # the replies' field integers
        self._q = self._qdot = None  # the last sample handed out, decoded
        self._wire_torque: list[int] | None = None
        self._sent_at = 0.0
        self._tick0 = 0.0
        self._cyclic_start = time.monotonic()

    def _who(self, j: int) -> str:
        joint = self.config.joints[j]
        return f"joint {joint.name!r} (CAN id {joint.can_id})"

    def _t(self) -> float:
        return self._k * self.period_s  # never accumulated: t_k = t0 + k dt, t0 = 0

    # --- start-up --------------------------------------------------------------------------------
    def start_up(self, t0: float) -> None:
        if t0 != 0.0:
            raise DriveSetupError(f"MIT-mode drives carry no time: a run over them starts at t = 0 s, not {t0!r} s")
        self.stop()
        while self.bus.recv(0.0) is not None:
            pass  # the answers to the last session's "exit motor mode"
        self._reset_run_state()
        pending = set(range(self.n_joints))
        deadline = time.monotonic() + self.startup_timeout_s
        try:
            repeated = False
            while pending:
                for j in sorted(pending):
                    self._send(self._special(j, ENTER_MOTOR_MODE))
                retry = min(deadline, time.monotonic() + ENTER_RETRY_S)
                self._collect(pending, retry)
                if pending and time.monotonic() >= deadline:
                    raise DriveSetupError(f"{', '.join(map(self._who, sorted(pending)))} did not answer "
                                          f"\"enter motor mode\" on {self.bus_name} within "
                                          f"{self.startup_timeout_s:g} s: is the drive there?")
                repeated = repeated or bool(pending)
            # a repeated "enter" may still be answered (replies carry no sequence number): those answers
            # must not pass for the first period's
            quiet = time.monotonic() + (ENTER_RETRY_S if repeated else 0.0)
            while (msg := self.bus.recv(max(0.0, quiet - time.monotonic()))) is not None:
                if msg.arbitration_id != self.config.master_id:
                    self._other(msg)
        except (DriveSetupError, SafeStop, can.CanError) as error:
            self._exit_all()
            if isinstance(error, DriveSetupError):
                raise
            raise DriveSetupError(f"bringing up the drives on {self.bus_name} failed: {error}") from None
        self.times, self.traffic = CycleTimes(self.period_s), BusTraffic()  # the cyclic exchange's alone
        self._stopped = False

    def start_cyclic(self, epoch: float) -> None:
        self._cyclic_start = self._tick0 = epoch  # the wall-clock schedule's k = 0 (monotonic s)

    def _special(self, j: int, data: bytes) -> can.Message:
        return can.Message(arbitration_id=self.config.joints[j].can_id, data=data, is_extended_id=False)

    # --- the cycle -------------------------------------------------------------------------------
    def read(self) -> JointSample:
        if self._stopped:
            raise SafeStop("the bus master is stopped (start() first)")
        t = self._t()
        if self._k:
            pending = set(range(self.n_joints))
            self._collect(pending, self._sent_at + self._reply_timeout_s)
            if pending:
                raise SafeStop(f"t = {t:.6f} s: no reply from {', '.join(map(self._who, sorted(pending)))} within "
                               f"{self._reply_timeout_s * 1e3:g} ms of its command: the drive is silent, or out of "
                               "motor mode")
        q, qdot = self._check_replies(t)
        if self.mode == "realtime":
            tick = self._tick0 + self._k * self.period_s
            if (wait := tick - time.monotonic()) > 0:
                time.sleep(wait)
            elif -wait > self.period_s:  # behind by whole periods: the clock slips, no burst to catch up
                self.times.skipped_cycles += int(-wait / self.period_s)
                self._tick0 -= wait
            now = time.time()
            self.times.sync_seen.append(now)
            self.times.sync.append(now)
        return JointSample(t, q, qdot)

    def write(self, tau: np.ndarray) -> None:
        values = tau.tolist() if isinstance(tau, np.ndarray) else [float(x) for x in tau]
        if not all(map(math.isfinite, values)):
            check_torque(np.asarray(values), self._t())  # raises: a non-finite torque never reaches the wire
        wire, clamped = self.codec.limit_torque(self.codec.torque_to_wire(values))
        self.clamped_commands += any(clamped)
        if self.mode == "lockstep":
            self.times.sync.append(time.time())
        self._sent_at = time.monotonic()
        for (head, kd_low), msg, sent, t in zip(self._prefix, self._msgs, self._sent_commands, wire):
            msg.data = data = head + bytes((kd_low | (t >> 8), t & 0xFF))
            sent.append(data)  # _send's record, the queue looked up once
            self._send_recorded(msg)
        self.times.rpdos_out.append(time.time())
        self._wire_torque = wire
        self._k += 1

    def applied(self) -> np.ndarray | None:
        """The joint torques (N m) the drives apply over the period just written: the decode of the
        torque fields sent (kp = kd = 0; the drives clamp only to the field's range, which the master's
        clamp is inside); None before the first write."""
        return None if self._wire_torque is None else self.codec.torque_from_wire(self._wire_torque)

    def _send(self, msg: can.Message) -> None:
        self._sent.record(msg.arbitration_id, msg.data)  # before the send: an echo cannot come back sooner
        self._send_recorded(msg)

    def _send_recorded(self, msg: can.Message) -> None:
        try:
            self.bus.send(msg)
        except can.CanError as error:
            raise SafeStop(f"t = {self._t():.6f} s: cannot send on {self.bus_name}: {error}") from None
        self.traffic.count(msg.dlc)

    def _collect(self, pending: set[int], deadline: float) -> None:
        """Replies until every joint in pending has answered or the deadline (monotonic) passes."""
        recv, index, master_id, count = self.bus.recv, self._index, self.config.master_id, self.traffic.count
        while pending:
            msg = recv(0.0)  # in lockstep on the synchronous bus the replies are queued already
            if msg is None:
                msg = recv(min(0.05, max(0.0, deadline - time.monotonic())))
                if msg is None:
                    if time.monotonic() >= deadline:
                        return
                    continue
            count(msg.dlc)
            if msg.arbitration_id != master_id or msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame \
                    or msg.is_fd:  # wire.is_unsupported
                self._other(msg)
                continue
            if msg.dlc != REPLY_LENGTH:
                self.wire.wrong_length += 1
                continue
            data = msg.data
            j = index.get(data[0])
            if j is None:
                self.wire.unexpected_node += 1
            elif j not in pending:
                self.wire.malformed += 1  # a second reply to one command, or one nobody asked for
            else:
                self._positions[j] = (data[1] << 8) | data[2]
                self._velocities[j] = (data[3] << 4) | (data[4] >> 4)
                pending.discard(j)
                if not pending:
                    self.times.tpdos_in.append(msg.timestamp)

    def _other(self, msg: can.Message) -> None:
        if is_unsupported(msg):
            self.wire.unsupported_frame += 1
        elif msg.arbitration_id in self._command_ids:
            if self._sent.is_echo(msg.arbitration_id, msg.data):  # our own frame back (udp_multicast, receive-own)
                self.wire.own_echo += 1
                self.traffic.uncount(msg.dlc)
            else:
                self.wire.forged_own_id += 1  # a command this master did not send: another master or a forger
        elif msg.arbitration_id == self.config.master_id:
            self.wire.malformed += 1  # a reply outside the cycle
        else:
            self.wire.unknown_id += 1

    def _check_replies(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The replies decoded, after the plausibility checks."""
        codec, n = self.codec, self.n_joints
        for j in range(n):
            if self._positions[j] in (0, P_TOP):
                raise SafeStop(f"t = {t:.6f} s: {self._who(j)} reports its position at the end of its field "
                               f"(+-{self.config.joints[j].p_max_rad:g} rad): out of range")
            if self._velocities[j] in (0, V_TOP):
                raise SafeStop(f"t = {t:.6f} s: {self._who(j)} reports its velocity at the end of its field "
                               f"(+-{self.config.joints[j].v_max_rad_s:g} rad/s): out of range")
        q, qdot = codec.positions_from_wire(self._positions), codec.velocities_from_wire(self._velocities)
        if self._q is not None:
            dt = self.period_s
            for j in range(n):
                jump = q[j] - self._q[j] - dt * 0.5 * (qdot[j] + self._qdot[j])
                if abs(jump) > self._slack[j]:
                    raise SafeStop(f"t = {t:.6f} s: {self._who(j)} reports a position {q[j]:.6f} rad, "
                                   f"{jump:+.6f} rad from the last one advanced at its velocity: implausible "
                                   f"(max_jump_rad {self.config.plausibility.max_jump_rad:g})")
        self._q, self._qdot = q, qdot
        return np.array(q), np.array(qdot)

    # --- safe state and the end ------------------------------------------------------------------
    def _exit_all(self) -> None:
        """ "Exit motor mode" to every drive: no torque; best effort."""
        for j in range(self.n_joints):
            try:
                msg = self._special(j, EXIT_MOTOR_MODE)
                self._sent.record(msg.arbitration_id, msg.data)
                self.bus.send(msg)
            except can.CanError:
                pass  # a drive with a command watchdog goes to zero torque on its own; most have none

    def stop(self) -> None:
        if self._stopped:
            return
        self._stopped = True
        self._exit_all()
        release_collector()

    def close(self) -> None:
        self.stop()

    def report(self) -> dict:
        return bus_report(self.bus_name, self.mode, self.actuation, self._k, self.period_s, self.cycle_load,
                          self.traffic, self.wire, self.times, time.monotonic() - self._cyclic_start)

    def __enter__(self) -> "MitMaster":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
