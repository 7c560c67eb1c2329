"""The fixed-period run loop: read the hardware, step the controller, write the torque, record.
The same loop drives the in-process plant and the CAN bus master (see core.hardware)."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from itertools import islice

import numpy as np

from controller.base import Controller
from controller.reference import Reference, ReferenceSample
from core.events import Event
from core.hardware import HardwareInterface, SafeStop
from core.trace import APPLIED_TORQUE, Shape, Trace, TraceSpillError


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
    look-ups, calls elsewhere are passed through. block_s: simulated time (s) of one block.
    sample_floats(t) gives the same values as plain floats (controller.reference.FloatSamples: here
    tuples), the last instant's kept: the controller and the loop share one look-up per period. In
    the loop's order (t_k, then t_k+1 computed as t0 + (k + 1) dt) a look-up is the next row of the
    block, made only then: a block holds flat lists of floats, not a container per period, which
    would keep the garbage collector busy (a full collection of the project takes ~15 ms)."""

    def __init__(self, reference: Reference, t0: float, period_s: float, n_steps: int, block_s: float = 2.0):
        self.n_joints = reference.n_joints
        self._reference, self._t0, self._period_s, self._n_steps = reference, t0, period_s, n_steps
        self._block_steps = max(1, min(n_steps, 1 << 16, round(block_s / period_s)))
        self._first, self._end = -1, -1  # the grid indices of the table's first row and past its last; none yet
        self._table: ReferenceSample | None = None
        self._flat: list[list[float]] = []  # the table's fields, each flattened to floats
        self._rows: Iterator[tuple[tuple[float, ...], ...]] | None = None  # the block's rows from _next_k on
        self._next_k, self._next_t = -1, math.nan  # the grid instant whose row _rows gives next
        self._last: tuple[float, tuple[tuple[float, ...], ...] | None] = (math.nan, None)  # (t, sample_floats(t))

    def _grid_index(self, t: float) -> int | None:
        """k if t is the grid instant t_k of a period of the run, else None."""
        k = round((t - self._t0) / self._period_s)
        if 0 <= k < self._n_steps and abs(self._t0 + k * self._period_s - t) <= 1e-9 * self._period_s:
            return k
        return None

    def _block(self, k: int) -> ReferenceSample:
        first = k - k % self._block_steps
        if first != self._first:
            self._end = min(first + self._block_steps, self._n_steps)
            grid = self._t0 + np.arange(first, self._end) * self._period_s
            self._table, self._first = self._reference.sample_many(grid), first
            self._flat = [field.ravel().tolist() for field in self._table]
            self._rows, self._next_k, self._next_t = None, -1, math.nan  # no row of another block follows
        return self._table

    def __call__(self, t: float) -> ReferenceSample:
        k = self._grid_index(t)
        if k is None:
            return self._reference(t)
        q, qd, qdd, qddd = self._block(k)
        i = k - self._first
        return ReferenceSample(q[i], qd[i], qdd[i], qddd[i])

    def sample_floats(self, t: float) -> tuple[tuple[float, ...], ...]:
        """(q, qd, qdd, qddd) at t (s), each a tuple of floats, one per joint."""
        last_t, last = self._last
        if t == last_t:
            return last
        n = self.n_joints
        if t == self._next_t:
            k = self._next_k
            if self._rows is None:  # the first in order after a jump: the block's rows from here on
                start = (k - self._first) * n
                self._rows = zip(*(zip(*[islice(field, start, None)] * n) for field in self._flat))
            sample = next(self._rows)
        else:
            k = self._grid_index(t)
            if k is None:
                sample = tuple(tuple(field.tolist()) for field in self._reference(t))
                self._last = (t, sample)
                return sample
            self._block(k)
            start = (k - self._first) * n
            sample = tuple(tuple(field[start:start + n]) for field in self._flat)
            self._rows = None  # a caller that jumps (or computes t otherwise) never pays for skipping rows
        k += 1
        if k < self._end:
            self._next_k, self._next_t = k, self._t0 + k * self._period_s  # as the hardware computes t_k
        else:
            self._next_k, self._next_t = -1, math.nan  # the next block: through _block
        self._last = (t, sample)
        return sample


class _SignalSource:
    """The hardware's diagnostics or the controller's signals, for the trace: names and shapes fixed
    at the first period, then each period's values as floats in that order (values()). From the
    implementer's own flat row where it offers one (layout(), row(): the optional fast path, called
    directly), else flattened from its mapping (None for a period whose names are not the first
    period's)."""

    def __init__(self, implementer: object, mapping: str, layout: str, row: str):
        self._mapping = getattr(implementer, mapping)
        self._layout = getattr(implementer, layout, None)
        self._row = getattr(implementer, row, None) if self._layout is not None else None
        self.layout: dict[str, Shape] = {}
        self._last_mapping: dict = {}
        self.values: Callable[[], list[float] | None] = self._row or self._flattened

    def first(self) -> dict[str, Shape]:
        if self._row is not None:
            self.layout = dict(self._layout())
        else:
            self.layout = {name: np.shape(value) for name, value in self._mapping().items()}
        return self.layout

    def _flattened(self) -> list[float] | None:
        self._last_mapping = mapping = self._mapping()
        if mapping.keys() != self.layout.keys():
            return None
        row = []
        for value in mapping.values():
            if isinstance(value, np.ndarray):
                row += value.ravel().tolist()
            else:
                row.append(value)
        return row

    def by_name(self, values: list[float] | None) -> dict[str, np.ndarray | float]:
        """The period's values by name, given what values() returned for it."""
        if self._row is None:
            return self._last_mapping
        return _by_name(values, self.layout)


def _by_name(row: list[float], layout: dict[str, Shape]) -> dict[str, np.ndarray | float]:
    values, first = {}, 0
    for name, shape in layout.items():
        width = int(np.prod(shape, dtype=int))
        values[name] = np.array(row[first:first + width]).reshape(shape) if shape else row[first]
        first += width
    return values


def _float_samples(reference: Reference) -> Callable[[float], tuple[list[float], ...]]:
    """reference.sample_floats where it offers it (GridReference), else its samples as floats."""
    sample_floats = getattr(reference, "sample_floats", None)
    if sample_floats is not None:
        return sample_floats
    return lambda t: tuple(field.tolist() for field in reference(t))


def run_loop(controller: Controller, hardware: HardwareInterface, reference: Reference, period_s: float,
             n_steps: int, t0: float = 0.0, on_step: Callable[[int], None] | None = None) -> RunResult:
    """Run n_steps control periods from t0 (s), recording per period the measured state, the reference,
    the command `tau`, the applied torque `tau_applied` (where the hardware tells it), the hardware's
    diagnostics and the controller's signals. A SafeStop (from the hardware or the torque check)
    ends the run in the safe state with the trace kept up to the last complete period; so does a
    spilled trace's file that cannot be written (TraceSpillError, a full disk), with the trace kept
    up to the last period complete on disk. Signals of
    the same name from the loop, the hardware and the controller are a SignalClash, raised at the
    first period before any torque is written, the hardware stopped.

    Each period goes to the trace as one flat row of floats in the layout of the first period; a
    period that does not fit it (a mapping with other names, an applied torque appearing or going)
    is recorded by name instead."""
    trace = Trace(n_steps)
    result = RunResult(trace)
    diagnostics = _SignalSource(hardware, "diagnostics", "diagnostics_layout", "diagnostics_row")
    signals = _SignalSource(controller, "signals", "signal_layout", "signal_row")
    desired_at = _float_samples(reference)
    read, step, write, applied_of = hardware.read, controller.step, hardware.write, hardware.applied
    hardware_values, controller_values = diagnostics.values, signals.values
    hardware.start(t0)
    try:
        sample = hardware.read()
        controller.reset(t0, sample.q, sample.qdot)
        for k in range(n_steps):
            if k:
                sample = read()
            t, q, qdot = sample
            tau = step(t, q, qdot)
            qd, qd_dot, _, _ = desired_at(t)
            if not k:  # the names are fixed from the first period on: none may overwrite another
                own = {"t": (), "q": q.shape, "qdot": qdot.shape, "q_desired": (len(qd),),
                       "qdot_desired": (len(qd_dot),), "tau": np.shape(tau)}
                _check_signal_names({**own, APPLIED_TORQUE: None}, diagnostics.first(), signals.first())
            hardware_row, controller_row = hardware_values(), controller_values()
            fits = hardware_row is not None and controller_row is not None
            if fits:  # what the loop records of this period, before the hardware sees the torque
                row = [t, *q.tolist(), *qdot.tolist(), *qd, *qd_dot, *tau.tolist(), *hardware_row, *controller_row]
            write(tau)
            applied = applied_of()
            if not k:
                applied_layout = {} if applied is None else {APPLIED_TORQUE: applied.shape}
                trace.declare({**own, **diagnostics.layout, **signals.layout, **applied_layout})
                record_row = trace.record_row  # as declared: a trace over its memory budget binds its spilling one
            if fits and (applied is None) == (not applied_layout):
                if applied is not None:
                    row += applied.tolist()
                try:
                    record_row(k, row)
                except ValueError:  # a signal changed its size
                    fits = False
            else:
                fits = False
            if not fits:
                values = {"t": t, "q": q, "qdot": qdot, "q_desired": np.array(qd), "qdot_desired": np.array(qd_dot),
                          "tau": tau, **diagnostics.by_name(hardware_row), **signals.by_name(controller_row)}
                if applied is not None:
                    values[APPLIED_TORQUE] = applied
                trace.record(k, values)
            if on_step is not None:
                on_step(k)
        trace.flush()  # a spilled trace's last periods: a full disk ends the run here, not in its outputs
    except SignalClash:
        hardware.stop()
        raise
    except (SafeStop, TraceSpillError) as stop:
        hardware.stop()
        reasons = [str(stop)]
        try:
            trace.flush()
        except TraceSpillError as late:  # the disk filled up as the run stopped
            reasons.append(str(late))
        result.safe_stop = "; ".join(reasons)
        result.events.append(Event(trace["t"][-1] if trace.length else t0, f"safe stop: {result.safe_stop}", "error"))
    result.events = sorted(hardware.events() + result.events, key=lambda event: event.t_s)  # stable
    return result
