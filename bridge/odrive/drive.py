"""Plant side: virtual ODrive axes (firmware 0.6 CANSimple, one node id per joint) around ONE plant FMU.

Time is the master's requests. A real ODrive sends Get_Encoder_Estimates cyclically
(<axis>.config.can.encoder_msg_rate_ms) or answers a remote (RTR) request of it with the same id;
this project's master requests it every period (encoder_msg_rate_ms = 0 on the drive), so that
the sampling instant is the master's in lockstep and in real time alike. A period begins with a
request for an axis already answered since the last step: the drives then step the FMU over one
period (the timing's period_us) with the torques the axes hold (passthrough: a Set_Input_Torque
acts at once, "immediate" actuation), sample the state at the period's end (+ the scenario's
measurement noise), and every request of the period is answered from that sample. The plant is
reset at t = 0 when every axis has entered CLOSED_LOOP_CONTROL, after any was out of it (a new
session); the first request then samples t = 0.

ODrive's own fault behaviour: every frame addressed to an axis feeds its watchdog (as
Firmware/communication/can/can_simple.cpp does); in closed loop, none for watchdog_timeout_ms
(wall clock) sets axis error WATCHDOG_TIMER_EXPIRED, state IDLE and zero torque. An axis with an
error refuses closed loop until Clear_Errors. Input_Torque is clamped to the drive file's
torque_limit_nm (counted); a non-finite one is refused (counted) and the axis holds zero torque.
Heartbeats (Axis_Error, Axis_State) go out every heartbeat_msg_rate_ms of wall clock. The virtual
axes implement torque control only: closed loop is refused unless Set_Controller_Mode set
TORQUE_CONTROL with PASSTHROUGH input. Frames are read by poll() in the caller's thread or handed
to handle() by a synchronous bus (bridge.lockstep), as the CiA 402 drives are.

A virtual artefact: a request from any node is a period's start here (the plant steps on it), where
a real ODrive only reads its estimate; a master sharing the bus with another requester would see
the plant run ahead."""

from __future__ import annotations

import logging
import math
import time
from collections import deque
from dataclasses import asdict, dataclass, field

import can
import numpy as np

from bridge.odrive import cansimple as cs
from bridge.odrive.codec import OdriveCodec, f32_at_most
from bridge.odrive.config import OdriveConfig
from bridge.timing import Mode
from bridge.wire import SentFrames, WireCounters
from core.hardware import plant_diagnostics, plant_events
from core.measurement import MeasurementStage
from plant_fmu.plant import PlantError, PlantFmu, PlantState

log = logging.getLogger(__name__)


@dataclass
class AxisFault:
    period: int  # of the plant since its reset (-1: before the first step)
    joint: int
    error: int  # the ODrive error bits set
    text: str


@dataclass
class OdriveDriveReport:
    periods: int = 0  # plant steps
    replies_sent: int = 0  # Get_Encoder_Estimates answered
    torques_taken: int = 0  # Set_Input_Torque frames taken
    requests_before_start: int = 0  # estimates requested before the session's plant reset: not answered
    clamped: list[int] = field(default_factory=list)  # per joint: Input_Torque clamped to the limit
    refused_torques: list[int] = field(default_factory=list)  # per joint: non-finite Input_Torque
    faults: list[AxisFault] = field(default_factory=list)
    wire: WireCounters = field(default_factory=WireCounters)

    def summary(self) -> dict:
        out = asdict(self)
        out["ignored_frames"] = out.pop("wire")
        return out


class _Axis:
    def __init__(self, index: int, node_id: int, limit_nm: float):
        self.index, self.node_id, self.limit_nm = index, node_id, limit_nm
        self.state = cs.AXIS_STATE_IDLE
        self.error = cs.ERROR_NONE
        self.torque_mode = False  # TORQUE_CONTROL with PASSTHROUGH input set
        self.input_nm = 0.0  # motor side, float32, clamped
        self.fed = time.monotonic()  # the watchdog's last feed
        self.heartbeat = can.Message(arbitration_id=cs.arbitration_id(node_id, cs.HEARTBEAT), is_extended_id=False,
                                     data=bytes(8))
        self.estimates = can.Message(arbitration_id=cs.arbitration_id(node_id, cs.GET_ENCODER_ESTIMATES),
                                     is_extended_id=False, data=bytes(8))
        self.sent_estimates: deque[bytes] = deque()  # the drives' SentFrames queue of that id

    @property
    def closed_loop(self) -> bool:
        return self.state == cs.AXIS_STATE_CLOSED_LOOP_CONTROL


class VirtualDrives:
    """The virtual ODrive axes of all joints over one bus, around one PlantFmu (parameters set)."""

    def __init__(self, bus: can.BusABC, plant: PlantFmu, config: OdriveConfig, measurement: MeasurementStage,
                 mode: Mode = "lockstep"):
        if mode not in ("lockstep", "realtime"):
            raise ValueError(f"mode must be 'lockstep' or 'realtime', got {mode!r}")
        self.bus, self.plant, self.config, self.measurement, self.mode = bus, plant, config, measurement, mode
        self.codec = OdriveCodec(config.joints)
        self.axes = [_Axis(j, joint.node_id, f32_at_most(joint.torque_limit_nm)) for j, joint in enumerate(config.joints)]
        n = len(self.axes)
        self.report = OdriveDriveReport(clamped=[0] * n, refused_torques=[0] * n)
        handlers = {cs.SET_AXIS_STATE: self._on_set_axis_state, cs.GET_ENCODER_ESTIMATES: self._on_estimates_request,
                    cs.SET_CONTROLLER_MODE: self._on_controller_mode, cs.SET_INPUT_TORQUE: self._on_input_torque,
                    cs.CLEAR_ERRORS: self._on_clear_errors}
        self._handlers = {cs.arbitration_id(a.node_id, cmd): (a, handler) for a in self.axes
                          for cmd, handler in handlers.items()}
        self._nodes = {a.node_id for a in self.axes}
        self._heartbeat_ids = frozenset(a.heartbeat.arbitration_id for a in self.axes)
        self._estimate_ids = frozenset(a.estimates.arbitration_id for a in self.axes)
        self._sent = SentFrames(depth=4)  # per id: to tell an echo of our frames from a forged one
        for a in self.axes:
            a.sent_estimates = self._sent.queue(a.estimates.arbitration_id)
        self._period_s = config.period_s
        self._watchdog_s = config.timing.watchdog_timeout_ms / 1e3
        self._heartbeat_s = config.timing.heartbeat_msg_rate_ms / 1e3
        self._next_heartbeat = time.monotonic()
        self._running = False  # the plant was reset (estimates are answered from then on)
        self._left_closed_loop = False  # an axis left closed loop since the plant's reset
        self._was_closed_loop = False
        self._k = -1
        self._state: PlantState | None = None
        self._wire_state: tuple[list[float], list[float]] = ([0.0] * n, [0.0] * n)
        self._answered: set[int] = set()
        self._plant_failed = False

    # --- life cycle ------------------------------------------------------------------------------
    def boot(self) -> None:
        """Power-on: IDLE, no error; heartbeats from now on."""
        self._next_heartbeat = time.monotonic()
        self._send_heartbeats()

    def close(self) -> None:
        pass

    @property
    def all_released(self) -> bool:
        """True once every axis was in closed loop and none is any more (the master ended its session)."""
        return self._was_closed_loop and not any(a.closed_loop for a in self.axes)

    # --- frames ----------------------------------------------------------------------------------
    def poll(self, timeout_s: float) -> bool:
        """Handle the frames that have come, waiting up to timeout_s for the first (less when a
        heartbeat or a watchdog is due), then judge the axis watchdogs. True if any came from another
        node than these drives. The watchdogs are judged with the receive queue drained, so that a
        stall of this process is not blamed on a master whose frames wait in the queue (or after
        watchdog_timeout_ms of frames without the queue emptying: drives that cannot keep up are no safer)."""
        timeout_s = max(0.0, min(timeout_s, self._next_deadline() - time.monotonic()))
        msg = self.bus.recv(timeout_s)
        other = False
        started = time.monotonic()
        while msg is not None:
            other |= not self._is_own(msg)
            self.handle(msg)
            if time.monotonic() - started > self._watchdog_s:
                break
            msg = self.bus.recv(0.0)
        self.check_watchdogs()
        return other

    def _next_deadline(self) -> float:
        deadline = self._next_heartbeat
        for a in self.axes:
            if a.closed_loop:
                deadline = min(deadline, a.fed + self._watchdog_s)
        return deadline

    def _is_own(self, msg: can.Message) -> bool:
        """A data frame on an id these axes send on: a heartbeat, or estimates (8 bytes: not a request)."""
        cob = msg.arbitration_id
        return not msg.is_remote_frame and (cob in self._heartbeat_ids or (cob in self._estimate_ids and msg.dlc == 8))

    def handle(self, msg: can.Message) -> None:
        """One frame (from poll(), or from a synchronous bus in the sender's thread)."""
        wire = self.report.wire
        if msg.is_extended_id or msg.is_error_frame or msg.is_fd:
            wire.unsupported_frame += 1
            return
        if self._is_own(msg):
            if self._sent.is_echo(msg.arbitration_id, msg.data):
                wire.own_echo += 1
            else:
                wire.forged_own_id += 1  # on an id these axes send on, not what they sent
            return
        entry = self._handlers.get(msg.arbitration_id)
        if entry is None:
            node, _ = cs.split_id(msg.arbitration_id)
            if node in self._nodes:
                wire.unknown_id += 1  # a command these axes do not take
            else:
                wire.unexpected_node += 1
            return
        axis, handler = entry
        axis.fed = time.monotonic()  # every frame addressed to the axis feeds its watchdog
        if msg.is_remote_frame and handler != self._on_estimates_request:
            wire.unsupported_frame += 1
            return
        handler(axis, msg)

    def _length_ok(self, msg: can.Message, *lengths: int) -> bool:
        if msg.dlc in lengths:
            return True
        self.report.wire.wrong_length += 1
        return False

    def _on_set_axis_state(self, axis: _Axis, msg: can.Message) -> None:
        if not self._length_ok(msg, 8):
            return
        requested = cs.SET_AXIS_STATE_PAYLOAD.unpack(msg.data)[0]
        if requested == cs.AXIS_STATE_IDLE:
            self._idle(axis)
        elif requested == cs.AXIS_STATE_CLOSED_LOOP_CONTROL:
            if axis.error == cs.ERROR_NONE and axis.torque_mode and not self._plant_failed:
                if not axis.closed_loop:
                    axis.input_nm = 0.0
                axis.state = cs.AXIS_STATE_CLOSED_LOOP_CONTROL
            # else refused, as an ODrive with an active error refuses to arm: the heartbeat shows it
        else:
            self.report.wire.malformed += 1  # calibration and the other states are not simulated
            return
        if all(a.closed_loop for a in self.axes) and (not self._running or self._left_closed_loop):
            self._start_simulation()  # a new session

    def _on_controller_mode(self, axis: _Axis, msg: can.Message) -> None:
        if not self._length_ok(msg, 8):
            return
        control, inputs = cs.SET_CONTROLLER_MODE_PAYLOAD.unpack(msg.data)
        if (control, inputs) != (cs.CONTROL_MODE_TORQUE_CONTROL, cs.INPUT_MODE_PASSTHROUGH):
            self.report.wire.malformed += 1  # only torque control is simulated
            return
        axis.torque_mode = True

    def _on_input_torque(self, axis: _Axis, msg: can.Message) -> None:
        if msg.dlc != 8:  # _length_ok, inline: once per joint and period
            self.report.wire.wrong_length += 1
            return
        value = cs.SET_INPUT_TORQUE_PAYLOAD.unpack(msg.data)[0]
        self.report.torques_taken += 1
        if not math.isfinite(value):
            self.report.refused_torques[axis.index] += 1
            axis.input_nm = 0.0
            return
        clamped = min(max(value, -axis.limit_nm), axis.limit_nm)
        if clamped != value:
            self.report.clamped[axis.index] += 1
        if axis.closed_loop:
            axis.input_nm = clamped

    def _on_clear_errors(self, axis: _Axis, msg: can.Message) -> None:
        if self._length_ok(msg, 0, 1):  # 0.6: one byte Identify; 0.5: no data
            axis.error = cs.ERROR_NONE

    def _on_estimates_request(self, axis: _Axis, msg: can.Message) -> None:
        if not msg.is_remote_frame and msg.dlc != 0:
            self.report.wire.wrong_length += 1  # a request is remote, or a data frame without data
            return
        if not self._running:
            self.report.requests_before_start += 1
            return
        if axis.index in self._answered:  # a new period: step, then sample its end
            self._answered.clear()
            self._advance()
            # also from here, so that the heartbeats keep up with a synchronous bus's sender even
            # when the thread running check_watchdogs is starved (a loaded machine)
            self._heartbeats_if_due(time.monotonic())
        self._answered.add(axis.index)
        turns, turns_s = self._wire_state
        msg_out = axis.estimates
        msg_out.data = data = cs.ENCODER_ESTIMATES_PAYLOAD.pack(turns[axis.index], turns_s[axis.index])
        axis.sent_estimates.append(data)  # SentFrames.record, the queue looked up once
        self.bus.send(msg_out)
        self.report.replies_sent += 1

    # --- the plant -------------------------------------------------------------------------------
    def _start_simulation(self) -> None:
        try:
            self._state = self.plant.reset(0.0)
        except PlantError as error:
            self._plant_fault(f"plant FMU reset failed: {error}")
            return
        self.measurement.reset()
        self._k = 0
        self._answered.clear()
        self._running = self._was_closed_loop = True
        self._left_closed_loop = False
        self._sample()

    def _advance(self) -> None:
        """Step the FMU over [t_k, t_k+1] with the torques the axes hold, then sample t_k+1."""
        if self._plant_failed:
            return
        wire = [a.input_nm if a.closed_loop else 0.0 for a in self.axes]
        try:
            self._state = self.plant.step(self._k * self._period_s, self._period_s, self.codec.torque_from_wire(wire))
        except PlantError as error:
            self._plant_fault(f"plant FMU failed: {error}")
            return
        self._k += 1
        self.report.periods += 1
        self._sample()

    def _sample(self) -> None:
        s = self._state
        q, qdot = self.measurement(self._k * self._period_s, s.q, s.qdot)
        self._wire_state = self.codec.state_to_wire(q, qdot)

    def _plant_fault(self, text: str) -> None:
        log.warning("%s", text)
        self._plant_failed = True
        for a in self.axes:
            self._fault(a, 0x2, text)  # SYSTEM_LEVEL

    # --- faults and heartbeats -------------------------------------------------------------------
    def _idle(self, axis: _Axis) -> None:
        if axis.closed_loop:
            self._left_closed_loop = True  # closed loop again for all axes: a new session
        axis.state = cs.AXIS_STATE_IDLE
        axis.input_nm = 0.0

    def _fault(self, axis: _Axis, error: int, text: str) -> None:
        axis.error |= error
        self._idle(axis)
        self.report.faults.append(AxisFault(self._k, axis.index, error, text))
        log.warning("axis %s (node %d): %s: %s", self.config.joints[axis.index].name, axis.node_id,
                    cs.error_text(error), text)

    def check_watchdogs(self) -> None:
        """The axis watchdogs, and the heartbeats when due."""
        now = time.monotonic()
        for a in self.axes:
            if a.closed_loop and now - a.fed > self._watchdog_s:
                self._fault(a, cs.ERROR_WATCHDOG_TIMER_EXPIRED, f"no frame for {(now - a.fed) * 1e3:.0f} ms")
        self._heartbeats_if_due(now)

    def _heartbeats_if_due(self, now: float) -> None:
        if now >= self._next_heartbeat:
            self._send_heartbeats()
            self._next_heartbeat = max(self._next_heartbeat + self._heartbeat_s, now)

    def _send_heartbeats(self) -> None:
        for a in self.axes:
            a.heartbeat.data = cs.HEARTBEAT_PAYLOAD.pack(a.error, a.state, 0, 0)
            self._sent.record(a.heartbeat.arbitration_id, a.heartbeat.data)
            self.bus.send(a.heartbeat)

    # --- what the plant side knows ---------------------------------------------------------------
    def diagnostics(self) -> dict[str, np.ndarray | float]:
        return {} if self._state is None else plant_diagnostics(self._state)

    def events(self) -> list:
        return plant_events(self.plant.take_messages())

    def states(self) -> list[int]:
        return [a.state for a in self.axes]

    def errors(self) -> list[int]:
        return [a.error for a in self.axes]

    def applied_torque_nm(self) -> np.ndarray:
        return self.codec.torque_from_wire([a.input_nm if a.closed_loop else 0.0 for a in self.axes])
