"""A toy drive protocol, registered from the tests to show that a protocol is one folder and one
`bridge.protocols.register()`: per joint one request frame carrying a float32 torque (N m) and one
reply carrying float32 position (rad) and velocity (rad/s); no SYNC, no start-up beyond one START
frame carrying t0 (float64); lockstep, immediate actuation only.

The drives step the plant once every joint's request of the period is in, then reply with the state
sampled at the period's end (after the scenario's measurement stage); START resets the plant and
replies with the state at t0."""

from __future__ import annotations

import struct
from dataclasses import dataclass

import can
import numpy as np
from cantools.database.can import Database, Message, Node, Signal
from cantools.database.conversion import BaseConversion

from bridge.drive_config import DriveConfig
from bridge.protocols import PlantSideViews
from bridge.timing import CycleTimes
from bridge.wire import WireCounters
from core.hardware import JointSample, SafeStop, check_torque, plant_diagnostics, plant_events

START_ID = 0x010
REQUEST = struct.Struct("<f")  # torque, N m
REPLY = struct.Struct("<ff")  # position rad, velocity rad/s
START = struct.Struct("<d")  # t0, s


@dataclass(frozen=True)
class ToyJoint:
    name: str
    request_id: int
    reply_id: int


@dataclass(frozen=True)
class ToyConfig(DriveConfig):
    period_s: float  # the drives learn no period over the bus: the drive file gives it


def _f32(values) -> list[float]:
    return [struct.unpack("<f", struct.pack("<f", float(v)))[0] for v in values]


class ToyCodec:
    """float32 on the wire: the only quantization; no torque limit of its own."""

    def __init__(self, n_joints: int):
        self.n_joints = n_joints

    def quantize_state(self, q, qdot):
        return np.array(_f32(q)), np.array(_f32(qdot))

    def torque_to_wire(self, tau_nm) -> list[float]:
        return _f32(tau_nm)

    def limit_torque(self, wire):
        return list(wire), [False] * len(wire)

    def torque_from_wire(self, wire) -> np.ndarray:
        return np.array(wire, dtype=float)


class ToyMaster(PlantSideViews):
    def __init__(self, bus, config: ToyConfig, period_s: float, actuation: str, diagnostics, events, bus_name: str):
        if actuation != "immediate":
            raise ValueError("the toy protocol applies torques at once: actuation must be 'immediate'")
        self.bus, self.config, self.period_s, self.bus_name = bus, config, period_s, bus_name
        self.n_joints = len(config.joints)
        self.times = CycleTimes(period_s)
        self.wire = WireCounters()
        self._diagnostics, self._events = diagnostics, events
        self._reply_index = {j.reply_id: i for i, j in enumerate(config.joints)}
        self._t0, self._k = 0.0, 0
        self._applied = np.zeros(self.n_joints)

    def start(self, t0: float) -> None:
        self._t0, self._k = t0, 0
        self._applied = np.zeros(self.n_joints)
        self.bus.send(can.Message(arbitration_id=START_ID, data=START.pack(t0), is_extended_id=False))

    def read(self) -> JointSample:
        q, qdot = [0.0] * self.n_joints, [0.0] * self.n_joints
        pending = set(self._reply_index)
        while pending:
            msg = self.bus.recv(1.0)
            if msg is None:
                raise SafeStop(f"no reply from {sorted(pending)} within 1 s")
            j = self._reply_index.get(msg.arbitration_id)
            if j is None or msg.dlc != REPLY.size:
                self.wire.unknown_id += 1
                continue
            q[j], qdot[j] = REPLY.unpack(msg.data)
            pending.discard(msg.arbitration_id)
        return JointSample(self._t0 + self._k * self.period_s, np.array(q), np.array(qdot))

    def write(self, tau) -> None:
        tau = np.asarray(tau, dtype=float)
        check_torque(tau, self._t0 + self._k * self.period_s)
        for joint, value in zip(self.config.joints, tau.tolist()):
            self.bus.send(can.Message(arbitration_id=joint.request_id, data=REQUEST.pack(value), is_extended_id=False))
        self._applied = np.array(_f32(tau))  # the drives step the plant with the float32 they unpack
        self._k += 1

    def applied(self) -> np.ndarray:
        return self._applied


    def stop(self) -> None:
        pass  # the toy drives hold no torque between requests

    def close(self) -> None:
        pass

    def report(self) -> dict:
        return {"bus": self.bus_name, "periods": self._k, "ignored_frames": self.wire.as_dict()}


class ToyDrives:
    def __init__(self, bus, plant, config: ToyConfig, measurement):
        self.bus, self.plant, self.config, self.measurement = bus, plant, config, measurement
        self._request_index = {j.request_id: i for i, j in enumerate(config.joints)}
        self._torque: dict[int, float] = {}
        self._state = None
        self._t0 = self._dt = 0.0
        self._k = 0
        self.report = WireCounters()
        self.all_released = False

    def boot(self) -> None:
        pass

    def check_watchdogs(self) -> None:
        pass

    def poll(self, timeout_s: float) -> bool:
        msg = self.bus.recv(timeout_s)
        if msg is not None:
            self.handle(msg)
        return msg is not None

    def handle(self, msg: can.Message) -> None:
        if msg.arbitration_id == START_ID:
            self._t0 = START.unpack(msg.data)[0]
            self._state, self._k = self.plant.reset(self._t0), 0
            self.measurement.reset()
            self._reply()
            return
        j = self._request_index.get(msg.arbitration_id)
        if j is None or msg.dlc != REQUEST.size or self._state is None:
            self.report.unknown_id += 1
            return
        self._torque[j] = REQUEST.unpack(msg.data)[0]
        if len(self._torque) == len(self._request_index):
            tau = np.array([self._torque[i] for i in range(len(self._request_index))])
            self._torque.clear()
            period_s = self.config.period_s
            self._state = self.plant.step(self._t0 + self._k * period_s, period_s, tau)
            self._k += 1
            self._reply()

    def _reply(self) -> None:
        period_s = self.config.period_s
        q, qdot = self.measurement(self._t0 + self._k * period_s, self._state.q, self._state.qdot)
        for joint, position, velocity in zip(self.config.joints, np.asarray(q).tolist(), np.asarray(qdot).tolist()):
            self.bus.send(can.Message(arbitration_id=joint.reply_id, data=REPLY.pack(position, velocity),
                                      is_extended_id=False))

    def diagnostics(self) -> dict:
        s = self._state
        return {} if s is None else plant_diagnostics(s)

    def events(self) -> list:
        return plant_events(self.plant.take_messages())

    def close(self) -> None:
        pass


class ToyProtocol:
    name = "toy"
    config_keys = ("period_s",)
    joint_keys = ("request_id", "reply_id")

    def read_config(self, common, root, joints):
        return ToyConfig(**common, period_s=root.number("period_s", positive=True), joints=tuple(
            ToyJoint(name, entry.integer("request_id"), entry.integer("reply_id")) for name, entry in joints))

    def codec(self, config, torque_limit_nm=()):
        if len(torque_limit_nm):
            raise ValueError("the toy protocol has no torque limit")
        return ToyCodec(len(config.joints))

    def master(self, bus, config, period_s, *, actuation, mode, torque_limit_nm=(), diagnostics=None, events=None,
               startup_timeout_s=10.0, bus_name=""):
        if mode != "lockstep" or len(torque_limit_nm):
            raise ValueError("the toy protocol runs lockstep without a torque limit")
        return ToyMaster(bus, config, period_s, actuation, diagnostics, events, bus_name)

    def virtual_drives(self, bus, plant, config, measurement, mode):
        return ToyDrives(bus, plant, config, measurement)

    def cycle_frame_lengths(self, config):
        return [REQUEST.size] * len(config.joints) + [REPLY.size] * len(config.joints)

    def database(self, config):
        def signal(name, start):
            return Signal(name, start, 32, byte_order="little_endian", is_signed=True,
                          conversion=BaseConversion.factory(scale=1, offset=0, is_float=True))

        messages = []
        for j in config.joints:
            messages.append(Message(j.request_id, f"REQUEST_{j.name}", REQUEST.size, [signal(f"{j.name}_torque", 0)]))
            messages.append(Message(j.reply_id, f"REPLY_{j.name}", REPLY.size,
                                    [signal(f"{j.name}_position", 0), signal(f"{j.name}_velocity", 32)]))
        return Database(messages, nodes=[Node("master")])


PROTOCOL = ToyProtocol()
