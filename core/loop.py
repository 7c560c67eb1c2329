"""The fixed-period run loop: read the hardware, step the controller, write the torque, record.
The same loop drives the in-process plant and the CAN bus master (see core.hardware)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from controller.base import Controller
from controller.reference import Reference, ReferenceSample
from core.events import Event
from core.hardware import HardwareInterface, SafeStop
from core.trace import APPLIED_TORQUE, Trace


@dataclass
class RunResult:
    trace: Trace
    safe_stop: str | None = None  # why the run ended in its safe state; None if it ran to the end
    events: list[Event] = field(default_factory=list)


class SignalClash(ValueError):
    """Two sources of the trace give a signal of the same name: one would overwrite the other."""


def _check_signal_names(measured: dict, hardware: dict, controller: dict) -> None:
    for name in sorted(measured.keys() & hardware.keys()):
        raise SignalClash(f"trace signal {name!r}: the hardware's diagnostics give one of the loop's own names")
    for name in sorted((measured.keys() | hardware.keys()) & controller.keys()):
        source = "measured (the loop's)" if name in measured else "hardware (diagnostics)"
        raise SignalClash(f"trace signal {name!r}: the controller gives one of the {source} signals")


class GridReference:
    """A reference evaluated vectorized on the loop's time grid t_k = t0 + k dt, a block of periods
    at a time (so memory does not grow with the run's length); calls at those instants are table
    look-ups, calls elsewhere are passed through. block_s: simulated time (s) of one block."""

    def __init__(self, reference: Reference, t0: float, period_s: float, n_steps: int, block_s: float = 2.0):
        self.n_joints = reference.n_joints
        self._reference, self._t0, self._period_s, self._n_steps = reference, t0, period_s, n_steps
        self._block_steps = max(1, min(n_steps, 1 << 16, round(block_s / period_s)))
        self._first = -1  # the grid index of the table's first row; none sampled yet
        self._table: ReferenceSample | None = None

    def _block(self, k: int) -> ReferenceSample:
        first = k - k % self._block_steps
        if first != self._first:
            grid = self._t0 + np.arange(first, min(first + self._block_steps, self._n_steps)) * self._period_s
            self._table, self._first = self._reference.sample_many(grid), first
        return self._table

    def __call__(self, t: float) -> ReferenceSample:
        k = round((t - self._t0) / self._period_s)
        if 0 <= k < self._n_steps and abs(self._t0 + k * self._period_s - t) <= 1e-9 * self._period_s:
            q, qd, qdd, qddd = self._block(k)
            i = k - self._first
            return ReferenceSample(q[i], qd[i], qdd[i], qddd[i])
        return self._reference(t)


def run_loop(controller: Controller, hardware: HardwareInterface, reference: Reference, period_s: float,
             n_steps: int, t0: float = 0.0, on_step: Callable[[int], None] | None = None) -> RunResult:
    """Run n_steps control periods from t0 (s), recording per period the measured state, the reference,
    the command `tau`, the applied torque `tau_applied` (where the hardware tells it), the hardware's
    diagnostics and the controller's signals. A SafeStop (from the hardware or the torque check)
    ends the run in the safe state with the trace kept up to the last complete period. Signals of
    the same name from the loop, the hardware and the controller are a SignalClash, raised at the
    first period before any torque is written, the hardware stopped."""
    trace = Trace(n_steps)
    result = RunResult(trace)
    hardware.start(t0)
    try:
        sample = hardware.read()
        controller.reset(t0, sample.q, sample.qdot)
        for k in range(n_steps):
            if k:
                sample = hardware.read()
            t = sample.t
            tau = controller.step(t, sample.q, sample.qdot)
            desired = reference(t)
            values = {"t": t, "q": sample.q, "qdot": sample.qdot, "q_desired": desired.q,
                      "qdot_desired": desired.qd, "tau": tau}
            diagnostics, signals = hardware.diagnostics(), controller.signals()
            if not k:  # the names are fixed from the first period on: none may overwrite another
                _check_signal_names({**values, APPLIED_TORQUE: None}, diagnostics, signals)
            values.update(diagnostics)
            values.update(signals)
            hardware.write(tau)
            applied = hardware.applied()
            if applied is not None:
                values[APPLIED_TORQUE] = applied
            trace.record(k, values)
            if on_step is not None:
                on_step(k)
    except SignalClash:
        hardware.stop()
        raise
    except SafeStop as stop:
        hardware.stop()
        result.safe_stop = str(stop)
        result.events.append(Event(trace["t"][-1] if trace.length else t0, f"safe stop: {stop}", "error"))
    result.events = sorted(hardware.events() + result.events, key=lambda event: event.t_s)  # stable
    return result
