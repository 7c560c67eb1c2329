"""Plant side: the virtual MIT-mode drives of all joints around ONE plant FMU.

No SYNC, no time on the wire: a period is one command per joint. Once every joint in motor mode
has its command of the period, the drives apply tau = tau_ff + kp (p - q) + kd (v - qdot) (with
kp = kd = 0, the default, tau_ff alone; q and qdot the drive's own reading, clamped to +-T_MAX),
step the FMU over one period of the drive file's [simulation] period_s, sample the state at the
period's end (+ the scenario's measurement noise), quantize it in the codec and answer each command
with it. So a torque acts over the period it was computed for (the actuation timing "immediate");
the simulated period is integrated on the commands' arrival, in lockstep and in real time alike
(a real drive answers at once with the state it has: from the controller's side that is one period
later, "next_period").

"Enter motor mode" (FF..FC) to the first joint resets the plant at t = 0 and is answered with the
state at t0; "exit" (FF..FD) leaves motor mode (no torque from then on); "set zero" (FF..FE) makes
the present position the drive's zero (the master never sends it: the codec's equivalence assumes
none). Out of motor mode a command is counted, applies nothing and is not answered.

Watchdog: most MIT-mode firmwares have none (a drive keeps its last command's torque, and its
spring, when the master goes silent). Here it is optional: [timing] command_timeout_ms > 0 makes
a drive in motor mode that gets no command for that long fault: zero torque, out of motor mode,
no more replies, which the master sees as a drive gone silent."""

from __future__ import annotations

import logging
import time
from dataclasses import asdict, dataclass, field

import can
import numpy as np

from bridge.mit.codec import (COMMAND_LENGTH, ENTER_MOTOR_MODE, EXIT_MOTOR_MODE, KD_BITS, KP_BITS, P_BITS,
                              SET_ZERO, T_BITS, V_BITS, MitCodec, float_to_uint, pack_reply, uint_to_float,
                              unpack_command)
from bridge.mit.config import MitConfig
from bridge.timing import Mode, period_us
from bridge.wire import SentFrames, WireCounters
from core.hardware import plant_diagnostics, plant_events
from core.measurement import MeasurementStage
from plant_fmu.plant import PlantError, PlantFmu, PlantState

log = logging.getLogger(__name__)


@dataclass
class DriveFault:
    period: int  # periods stepped since the plant reset when it happened
    joint: int
    text: str


@dataclass
class DriveReport:
    periods: int = 0
    commands_taken: int = 0
    replies_sent: int = 0
    ignored_commands: int = 0  # commands out of motor mode
    zeroed: int = 0  # "set zero" frames taken
    clamped: list[int] = field(default_factory=list)  # per joint: torques (impedance included) clamped to T_MAX
    faults: list[DriveFault] = field(default_factory=list)
    wire: WireCounters = field(default_factory=WireCounters)

    def summary(self) -> dict:
        """What `sofntsm drive` prints when it ends."""
        out = asdict(self)
        out["ignored_frames"] = out.pop("wire")
        return out


class VirtualDrives:
    """bus: an open python-can bus (the caller owns it). plant: parameters set, reset at enter motor
    mode. measurement: the scenario's measurement stage, applied before the codec. mode: no
    difference to the drives (the commands pace them), accepted for the protocol's interface."""

    def __init__(self, bus: can.BusABC, plant: PlantFmu, config: MitConfig, measurement: MeasurementStage,
                 mode: Mode = "lockstep"):
        if mode not in ("lockstep", "realtime"):
            raise ValueError(f"mode must be 'lockstep' or 'realtime', got {mode!r}")
        self.bus, self.plant, self.config, self.measurement = bus, plant, config, measurement
        self.codec = MitCodec(config.joints)
        n = self.n = len(config.joints)
        self._joints = config.joints
        self._index = {j.can_id: i for i, j in enumerate(config.joints)}
        self._dt = period_us(config.simulation.period_s) / 1e6
        self._timeout_s = config.timing.command_timeout_ms / 1e3
        self.report = DriveReport(clamped=[0] * n)
        self.motor = [False] * n
        self._zero = [0.0] * n  # rad, drive coordinates: what "set zero" subtracts
        self._commands: list[bytes | None] = [None] * n  # this period's command frames
        self._last_command = [0.0] * n  # monotonic s
        self._running = False
        self._k = 0
        self._state: PlantState | None = None
        self._measured = ([0.0] * n, [0.0] * n)  # drive coordinates: the encoder's q (zero applied) and qdot
        self._applied = [0.0] * n  # N m, drive coordinates, over the last period
        self._zero_torque = float_to_uint(0.0, -1.0, 1.0, T_BITS)  # a symmetric field's "zero": 2047
        self._torque_field = [self._zero_torque] * n  # the replies' torque fields
        self._fields: list[tuple[int, int]] = [(0, 0)] * n  # the replies' position and velocity fields
        self._released = self._entered = False
        self._reply = can.Message(arbitration_id=config.master_id, is_extended_id=False, data=bytes(6))
        self._sent = SentFrames(depth=2 * n)  # the replies of the last two periods: an echo, or forged
        self._sent_replies = self._sent.queue(config.master_id)
        self._directions = [j.direction for j in config.joints]
        self._field_limits = [(j.p_max_rad, j.v_max_rad_s) for j in config.joints]

    # --- life cycle ------------------------------------------------------------------------------
    def boot(self) -> None:
        """MIT-mode drives send nothing until spoken to."""

    def close(self) -> None:
        pass

    @property
    def all_released(self) -> bool:
        """True once the drives entered motor mode and the master made all exit it again."""
        return self._released

    # --- frames ----------------------------------------------------------------------------------
    def poll(self, timeout_s: float) -> bool:
        if self._timeout_s and any(self.motor):
            timeout_s = max(0.0, min(timeout_s, min(self._last_command) + self._timeout_s - time.monotonic()))
        msg = self.bus.recv(timeout_s)
        if msg is not None:
            self.handle(msg)
        self.check_watchdogs()
        return msg is not None and msg.arbitration_id != self.config.master_id

    def handle(self, msg: can.Message) -> None:
        wire = self.report.wire
        if msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame or msg.is_fd:  # wire.is_unsupported
            wire.unsupported_frame += 1
            return
        j = self._index.get(msg.arbitration_id)
        if j is None:
            if msg.arbitration_id != self.config.master_id:
                wire.unknown_id += 1
            elif self._sent.is_echo(msg.arbitration_id, msg.data):
                wire.own_echo += 1  # our replies, coming back (udp_multicast)
            elif msg.dlc and msg.data[0] in self._index:
                wire.forged_own_id += 1  # a reply "from" one of these drives that they did not send
            else:
                wire.unexpected_node += 1  # another drive's reply
            return
        if msg.dlc != COMMAND_LENGTH:
            wire.wrong_length += 1
            return
        data = bytes(msg.data)
        if data == ENTER_MOTOR_MODE:
            self._enter(j)
        elif data == EXIT_MOTOR_MODE:
            self._exit(j)
        elif data == SET_ZERO:
            self._set_zero(j)
        else:
            self._command(j, data)

    def check_watchdogs(self) -> None:
        """The optional command watchdog (command_timeout_ms > 0)."""
        if not self._timeout_s:
            return
        now = time.monotonic()
        for j in range(self.n):
            if self.motor[j] and now - self._last_command[j] > self._timeout_s:
                self._fault(j, f"no command for {(now - self._last_command[j]) * 1e3:.0f} ms "
                               f"(command_timeout_ms {self.config.timing.command_timeout_ms})")

    # --- special frames --------------------------------------------------------------------------
    def _enter(self, j: int) -> None:
        if not self._running:
            try:
                self._state = self.plant.reset(0.0)
            except PlantError as error:
                self._fault(j, f"plant FMU reset failed: {error}")
                return
            self.measurement.reset()
            self._k, self._running, self._zero = 0, True, [0.0] * self.n
            self._commands = [None] * self.n
            self._applied, self._torque_field = [0.0] * self.n, [self._zero_torque] * self.n
            self._sample()
        self.motor[j] = True
        self._entered, self._released = True, False
        self._last_command[j] = time.monotonic()
        self._send_reply(j)

    def _exit(self, j: int) -> None:
        self.motor[j] = False
        self._commands[j] = None
        self._applied[j], self._torque_field[j] = 0.0, self._zero_torque
        if self._running:
            self._send_reply(j)
        if not any(self.motor):
            self._running = False
            self._released = self._entered

    def _set_zero(self, j: int) -> None:
        if not self._running:
            return
        self._zero[j] += self._measured[0][j]
        self._measured[0][j] = 0.0
        self._encode_state()
        self.report.zeroed += 1
        self._send_reply(j)

    # --- the cycle -------------------------------------------------------------------------------
    def _command(self, j: int, data: bytes) -> None:
        if not self.motor[j]:
            self.report.ignored_commands += 1
            return
        self._commands[j] = data  # decoded when the period is complete
        self._last_command[j] = time.monotonic()
        self.report.commands_taken += 1
        for c, m in zip(self._commands, self.motor):
            if c is None and m:
                return  # a joint in motor mode has not commanded this period yet
        self._advance()

    def _torque(self, j: int, data: bytes) -> tuple[float, int, bool]:
        """The command's torque (N m, drive coordinates): tau_ff, plus the impedance when kp or kd is
        set; with its tau_ff field and whether the impedance acts."""
        joint = self._joints[j]
        p, v, kp, kd, t = unpack_command(data)
        tau = uint_to_float(t, -joint.t_max_nm, joint.t_max_nm, T_BITS)
        if not (kp or kd):  # tau_ff exactly, as the direct loop applies it
            return tau, t, False
        q, qdot = self._measured
        tau += (uint_to_float(kp, 0.0, joint.kp_max, KP_BITS)
                * (uint_to_float(p, -joint.p_max_rad, joint.p_max_rad, P_BITS) - q[j])
                + uint_to_float(kd, 0.0, joint.kd_max, KD_BITS)
                * (uint_to_float(v, -joint.v_max_rad_s, joint.v_max_rad_s, V_BITS) - qdot[j]))
        return tau, t, True

    def _advance(self) -> None:
        """Step the FMU over [t_k, t_k+1] with this period's commands, then answer each."""
        tau = [0.0] * self.n
        for j, (command, joint) in enumerate(zip(self._commands, self._joints)):
            if command is None or not self.motor[j]:
                continue
            value, field, impedance = self._torque(j, command)
            limited = min(max(value, -joint.t_max_nm), joint.t_max_nm)
            if limited != value:
                self.report.clamped[j] += 1
            self._applied[j] = limited
            # the reply's torque field: tau_ff's own when it acts alone (re-encoding its decode could land
            # one below it), else the torque applied
            self._torque_field[j] = field if not impedance else float_to_uint(limited, -joint.t_max_nm,
                                                                               joint.t_max_nm, T_BITS)
            tau[j] = joint.direction * limited
        self._commands = [None] * self.n
        t = self._k * self._dt  # never accumulated: t_k = t0 + k dt, t0 = 0
        try:
            self._state = self.plant.step(t, self._dt, np.array(tau))
        except PlantError as error:
            for j in range(self.n):
                if self.motor[j]:
                    self._fault(j, f"plant FMU failed: {error}")
            return
        self._k += 1
        self.report.periods += 1
        self._sample()
        for j in range(self.n):
            if self.motor[j]:
                self._send_reply(j)

    def _sample(self) -> None:
        state = self._state
        q, qdot = self.measurement(self._k * self._dt, state.q, state.qdot)
        d = self._directions
        self._measured = ([dj * x - z for dj, x, z in zip(d, np.asarray(q).tolist(), self._zero)],
                          [dj * x for dj, x in zip(d, np.asarray(qdot).tolist())])
        self._encode_state()

    def _encode_state(self) -> None:
        """The replies' position and velocity fields, from the drives' reading."""
        q, qdot = self._measured
        self._fields = [(float_to_uint(x, -p_max, p_max, P_BITS), float_to_uint(v, -v_max, v_max, V_BITS))
                        for x, v, (p_max, v_max) in zip(q, qdot, self._field_limits)]

    def _send_reply(self, j: int) -> None:
        p, v = self._fields[j]
        # bytes, not a bytearray: `virtual` deep-copies a bytearray slowly
        self._reply.data = pack_reply(self._joints[j].can_id, p, v, self._torque_field[j])
        self._reply.dlc = 6
        self._sent_replies.append(self._reply.data)  # SentFrames.record, the queue looked up once
        self.bus.send(self._reply)
        self.report.replies_sent += 1

    def _fault(self, j: int, text: str) -> None:
        self.motor[j] = False
        self._commands[j] = None
        self._applied[j], self._torque_field[j] = 0.0, self._zero_torque
        self.report.faults.append(DriveFault(self._k, j, text))
        log.warning("drive %s (CAN id %d): fault: %s", self._joints[j].name, self._joints[j].can_id, text)
        if not any(self.motor):
            self._running = False

    # --- what the plant side knows ---------------------------------------------------------------
    def diagnostics(self) -> dict[str, np.ndarray | float]:
        return {} if self._state is None else plant_diagnostics(self._state)

    def events(self) -> list:
        return plant_events(self.plant.take_messages())

    def applied_torque_nm(self) -> np.ndarray:
        """The joint torques acting over the last period (zero out of motor mode)."""
        return np.array([j.direction * (a if m else 0.0) for j, a, m in zip(self._joints, self._applied, self.motor)])
