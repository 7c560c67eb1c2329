"""The controller's view of its hardware, as ros2_control splits it: read() the measured joint
state, write() a torque command. The direct implementation runs the plant FMU in-process; the CAN
bus master (bridge/) offers the same interface, so the run loop never knows which it drives."""

from __future__ import annotations

import math
import re
from collections.abc import Iterable
from typing import Literal, NamedTuple, Protocol

import numpy as np

from plant_fmu.plant import PlantError, PlantFmu, PlantMessage, PlantState
from core.events import Event
from core.measurement import MeasurementStage

Actuation = Literal["immediate", "next_period"]
_FLOAT64 = np.dtype(float)
_new_tuple = tuple.__new__


class JointSample(NamedTuple):
    t: float  # s
    q: np.ndarray  # rad, as measured
    qdot: np.ndarray  # rad/s, as measured


class SafeStop(RuntimeError):
    """The run ended in its safe state (zero torque) for the reason given."""


class HardwareInterface(Protocol):
    """Optional, for the run loop's cheapest recording: diagnostics_layout() (diagnostics()' names
    and shapes, fixed from start() on) and diagnostics_row() (its values as one flat list of floats
    in that order), as DirectHardware offers them; without them the loop flattens diagnostics()."""

    n_joints: int

    def start(self, t0: float) -> None:
        """Bring the hardware up at time t0 (s), ready for the first read()."""

    def read(self) -> JointSample:
        """The measured joint state at the current period's sampling instant."""

    def write(self, tau: np.ndarray) -> None:
        """Command joint torques (N m) for the current period; in lockstep this advances the plant."""

    def applied(self) -> np.ndarray | None:
        """The joint torques (N m) the actuators apply over the period the last write() commanded:
        that command after the hardware's own clamp and quantization, or with "next_period" actuation
        the previous period's (zero for the first period); None where the hardware cannot tell. Called
        after write(); the array is not changed afterwards (the run loop records it as `tau_applied`)."""

    def diagnostics(self) -> dict[str, np.ndarray | float]:
        """What the plant side knows that a controller must not use (true state, disturbance, ...),
        at the current sampling instant, for traces; empty where the hardware cannot tell. A
        simulated plant gives plant_diagnostics(state)."""

    def events(self) -> list[Event]:
        """What happened on the plant side since the last call (a simulated plant's own events,
        such as a load change, and its warnings); none where the hardware cannot tell."""

    def stop(self) -> None:
        """Go to the safe state: zero torque, drives disabled."""


class WireCodec(Protocol):
    """The quantization a drive bus applies, whatever its protocol's wire values are (integers in
    device units, floats, ...): its drive protocol's codec (bridge.protocols, DriveProtocol.codec)."""

    def quantize_state(self, q: np.ndarray, qdot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(q in rad, qdot in rad/s) as the master decodes them from what the drives encode."""

    def torque_to_wire(self, tau_nm: np.ndarray) -> list:
        """Joint torques (N m) as the wire values the master sends."""

    def limit_torque(self, wire: list) -> tuple[list, list[bool]]:
        """The drives' own torque limit on wire values: (limited values, which joints were limited)."""

    def torque_from_wire(self, wire: list) -> np.ndarray:
        """Joint torques (N m) the drives apply from wire values."""


def plant_diagnostics(state: PlantState) -> dict[str, np.ndarray | float]:
    """A plant's true state as trace signals: q_true, qdot_true, qddot_true, tau_d (per joint) and
    the FMU's other outputs under their variable names (m2_actual)."""
    return {"q_true": state.q, "qdot_true": state.qdot, "qddot_true": state.qddot, "tau_d": state.tau_d,
            **state.extras}


_TIME_PREFIX = re.compile(r"^t = [-+0-9.eE]+ s: ")  # "t = 2 s: load change, ...": the event has its time


def plant_diagnostics_layout(state: PlantState) -> dict[str, tuple[int, ...]]:
    """plant_diagnostics' names and shapes, in the order of plant_diagnostics_row's values."""
    n = len(state.q)
    return {"q_true": (n,), "qdot_true": (n,), "qddot_true": (n,), "tau_d": (n,), **dict.fromkeys(state.extras, ())}


def plant_diagnostics_row(state: PlantState) -> list[float]:
    """plant_diagnostics' values as one flat list of floats (core.trace.Trace.record_row)."""
    return [*state.q.tolist(), *state.qdot.tolist(), *state.qddot.tolist(), *state.tau_d.tolist(),
            *state.extras.values()]


def plant_events(messages: Iterable[PlantMessage]) -> list[Event]:
    """A plant FMU's logged events and warnings as run events, at the end of the step they came in."""
    return [Event(m.t_s, _TIME_PREFIX.sub("", m.text, count=1), m.severity) for m in messages]


def check_torque(tau: np.ndarray, t: float) -> None:
    """A non-finite torque never reaches the plant: it ends the run in the safe state."""
    values = tau.tolist() if tau.__class__ is np.ndarray and tau.ndim == 1 else np.ravel(tau).tolist()
    if not all(map(math.isfinite, values)):  # on floats: numpy's call costs more than the check at a few joints
        raise SafeStop(f"t = {t:.6f} s: the controller returned a non-finite torque {values}")


class DirectHardware:
    """The plant FMU in-process, stepped one control period per write().

    measurement: the path from the plant's true state to what the controller sees (noise,
        quantization). torque_limit_nm: per joint; a command beyond it is clamped and counted, as a
        drive does. actuation: "immediate" (the torque computed at t_k acts over [t_k, t_k+1]) or
        "next_period" (it acts from t_k+1 on, as a drive applying synchronous RPDOs at the next SYNC).
    codec: the drive bus's quantization (a protocol's codec, bridge.protocols.for_config(config).codec(...)), so
        that this loop computes what a lockstep run over the bus computes: the measured state goes
        to wire integers and back after the measurement stage, the torque to per mille, through the
        drive's clamp to its max torque (which then is the torque limit: give no torque_limit_nm), and
        back to N m.
    """

    def __init__(self, plant: PlantFmu, period_s: float, measurement: MeasurementStage,
                 torque_limit_nm: np.ndarray | None = None, actuation: Actuation = "immediate",
                 codec: WireCodec | None = None):
        if actuation not in ("immediate", "next_period"):
            raise ValueError(f"actuation must be 'immediate' or 'next_period', got {actuation!r}")
        if codec is not None and torque_limit_nm is not None:
            raise ValueError("with a codec the torque limit is the codec's max torque: give no torque_limit_nm")
        self.codec = codec
        self.plant = plant
        self.period_s = period_s
        self.measurement = measurement
        self.torque_limit_nm = None if torque_limit_nm is None else np.asarray(torque_limit_nm, dtype=float)
        self.actuation = actuation
        self._immediate = actuation == "immediate"
        self.n_joints = plant.n_joints
        self.clamped_commands = 0  # commands beyond the torque limit, clamped
        self._t0 = 0.0
        self._k = 0
        self._state: PlantState | None = None
        self._pending = np.zeros(self.n_joints)
        self._applied = np.zeros(self.n_joints)

    def start(self, t0: float) -> None:
        self._t0, self._k = t0, 0
        self._state = self.plant.reset(t0)
        self.measurement.reset()
        self._pending = np.zeros(self.n_joints)
        self._applied = np.zeros(self.n_joints)
        self.clamped_commands = 0

    def read(self) -> JointSample:
        t = self._t0 + self._k * self.period_s  # never accumulated: t_k = t0 + k dt
        state = self._state
        q, qdot = self.measurement(t, state.q, state.qdot)
        if self.codec is not None:
            q, qdot = self.codec.quantize_state(q, qdot)
        return _new_tuple(JointSample, (t, q, qdot))  # JointSample(t, q, qdot), without its __new__'s frame

    def write(self, tau: np.ndarray) -> None:
        t = self._t0 + self._k * self.period_s
        if tau.__class__ is not np.ndarray or tau.dtype != _FLOAT64:  # the check costs less than asarray
            tau = np.asarray(tau, dtype=float)
        check_torque(tau, t)
        if self.codec is not None:
            wire, clamped = self.codec.limit_torque(self.codec.torque_to_wire(tau))
            self.clamped_commands += any(clamped)
            tau = self.codec.torque_from_wire(wire)
        elif self.torque_limit_nm is not None and np.any(np.abs(tau) > self.torque_limit_nm):
            self.clamped_commands += 1
            tau = np.clip(tau, -self.torque_limit_nm, self.torque_limit_nm)
        if self._immediate:
            self._applied = tau
        else:
            self._applied, self._pending = self._pending, tau
        try:
            self._state = self.plant.step(t, self.period_s, self._applied)
        except PlantError as error:  # a diverged or failed plant: the period is not complete, as a drive faults
            raise SafeStop(f"t = {t:.6f} s: the plant FMU failed: {error}") from error
        self._k += 1

    def applied(self) -> np.ndarray:
        return self._applied

    def diagnostics(self) -> dict[str, np.ndarray | float]:
        return plant_diagnostics(self._state)

    def diagnostics_layout(self) -> dict[str, tuple[int, ...]]:
        """diagnostics()' names and shapes (the run loop's flat-row path)."""
        return plant_diagnostics_layout(self._state)

    def diagnostics_row(self) -> list[float]:
        """diagnostics()' values, flat, in diagnostics_layout()'s order."""
        return plant_diagnostics_row(self._state)

    def events(self) -> list[Event]:
        return plant_events(self.plant.take_messages())

    def stop(self) -> None:
        self._applied = np.zeros(self.n_joints)  # nothing more is stepped: the plant is left unpowered
