"""The trace of one run: every signal at every control period, in one array allocated once."""

from __future__ import annotations

import csv
import os
import struct
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

# the signal of the torque the actuators applied (N m, core.hardware.HardwareInterface.applied), which
# the run loop records where the hardware can tell; `tau` is the controller's command
APPLIED_TORQUE = "tau_applied"

Shape = tuple[int, ...]  # of one period's value of a signal: () a scalar, (n,) one per joint
Layout = Mapping[str, Shape]  # signals by name in the order of their values in a flat row

_CSV_ROWS_PER_CHUNK = 4096  # rows formatted at a time: writing a long trace costs no more memory than this


class Trace:
    """Signals by name, each an array with one row per control period (shape (length,) or
    (length, n)), all of them columns of one float64 array of n_steps rows, allocated when the first
    period is recorded: a run's trace costs n_steps x (its floats per period) x 8 bytes and nothing
    per period besides.

    A period is recorded either as a mapping name -> value (record: a name first seen in a later
    period is NaN in the periods before it, a name a period lacks is NaN there) or, once the layout
    is declared, as a flat row of floats in the layout's order (record_row), the cheapest way."""

    def __init__(self, n_steps: int):
        self.n_steps = n_steps  # the planned length; a run that stops early is shorter
        self._columns: dict[str, tuple[int, int, Shape]] = {}  # name -> (first column, width, shape)
        self._data = np.empty((n_steps, 0))
        self._length = 0
        self._row_format: struct.Struct | None = None  # record_row's packing of one row into _data
        self._signals: tuple[int, dict[str, np.ndarray]] = (0, {})  # (for which length, views)

    @property
    def length(self) -> int:
        return self._length

    @property
    def nbytes(self) -> int:
        """The bytes the trace holds: its array, allocated for n_steps rows."""
        return self._data.nbytes

    def declare(self, layout: Layout) -> None:
        """Fix the signals (names and shapes, in the order of record_row's values) before the first
        period; a mapping recorded later may still add names."""
        if self._length:
            raise ValueError("the trace's layout is declared before its first period")
        self._columns, self._data = {}, np.empty((self.n_steps, 0))
        self._widen({name: tuple(shape) for name, shape in layout.items()})

    def record_row(self, k: int, row: Sequence[float]) -> None:
        """Period k as floats in the declared layout's order, each per-joint signal's values in
        joint order."""
        if k != self._length or k >= self.n_steps:
            self._refuse(k)
        try:
            self._row_format.pack_into(self._data, k * self._row_format.size, *row)
        except struct.error as error:
            raise ValueError(f"period {k}: {len(row)} values for the {self._data.shape[1]} of the layout") from error
        self._length = k + 1

    def record(self, k: int, values: Mapping[str, float | np.ndarray]) -> None:
        if k != self._length or k >= self.n_steps:
            self._refuse(k)
        arrays = {name: np.asarray(value, dtype=float) for name, value in values.items()}
        new = {name: value.shape for name, value in arrays.items() if name not in self._columns}
        if new:
            self._widen(new)
        row = self._data[k]
        if len(arrays) < len(self._columns):
            row[:] = np.nan
        for name, value in arrays.items():
            first, width, shape = self._columns[name]
            if value.shape != shape:
                raise ValueError(f"signal {name!r}: shape {value.shape} in period {k}, {shape} before")
            row[first:first + width] = value.ravel()
        self._length = k + 1

    def _refuse(self, k: int) -> None:
        if k >= self.n_steps:
            raise ValueError(f"period {k} recorded in a trace of {self.n_steps} periods")
        raise ValueError(f"period {k} recorded after period {self._length - 1}")

    def _widen(self, layout: Mapping[str, Shape]) -> None:
        """Columns for new signals, NaN in the periods recorded so far."""
        width = self._data.shape[1]
        for name, shape in layout.items():
            self._columns[name] = (width, int(np.prod(shape, dtype=int)), shape)
            width += self._columns[name][1]
        data = np.empty((self.n_steps, width))
        data[:self._length, :self._data.shape[1]] = self._data[:self._length]
        data[:self._length, self._data.shape[1]:] = np.nan
        self._data = data
        self._row_format = struct.Struct(f"={width}d")

    @property
    def signals(self) -> dict[str, np.ndarray]:
        """Views of the periods recorded so far, by name (none before the first period)."""
        length, views = self._signals
        if length != self._length:
            data = self._data[:self._length]
            views = {name: data[:, first] if shape == () else data[:, first:first + width].reshape(-1, *shape)
                     for name, (first, width, shape) in self._columns.items()} if self._length else {}
            self._signals = (self._length, views)
        return views

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]

    def __contains__(self, name: str) -> bool:
        return name in self.signals

    def names(self) -> list[str]:
        return list(self.signals)

    def columns(self) -> dict[str, np.ndarray]:
        """Flat columns, one per scalar: a per-joint signal "q" becomes "q1", "q2", ..."""
        flat = {}
        for name, values in self.signals.items():
            if values.ndim == 1:
                flat[name] = values
            else:
                for j in range(values.shape[1]):
                    flat[f"{name}{j + 1}"] = values[:, j]
        return flat

    def write_npz(self, path: Path) -> None:
        """Every signal with its shape, by name (numpy.load reads it back); never half-written."""
        partial = path.with_name(path.name + ".partial")
        with open(partial, "wb") as out:
            np.savez(out, **self.signals)
        os.replace(partial, path)

    def write_csv(self, path: Path) -> None:
        """Written to a temporary file and moved into place: never half-written."""
        columns = list(self.columns().items())
        partial = path.with_name(path.name + ".partial")
        with open(partial, "w", newline="") as out:
            writer = csv.writer(out)
            writer.writerow(name for name, _ in columns)
            for start in range(0, self._length if columns else 0, _CSV_ROWS_PER_CHUNK):
                chunk = [values[start:start + _CSV_ROWS_PER_CHUNK] for _, values in columns]
                # the rows as csv.writer writes floats (repr, never quoted, "\r\n"), joined here: 2x faster
                out.write("".join(",".join(map(repr, row)) + "\r\n" for row in np.column_stack(chunk).tolist()))
        os.replace(partial, path)
