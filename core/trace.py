"""The trace of one run: every signal at every control period, in one array allocated once, or, for a
run whose trace would exceed a memory budget, on disk.

Up to TRACE_MEMORY_BUDGET_BYTES (n_steps x floats per period x 8 bytes) the trace is one float64 array
in memory, as fast as it gets (record_row packs a row into it) and nothing else to manage. Above it
(at 1 kHz and 41 floats per period, runs longer than ~3.4 min) the rows go in blocks of
SPILL_BLOCK_ROWS to a spill file (core.trace_spill), so that the run holds one block, not the 1.2 GB
a 1 h run's trace is at 1 kHz. The design's reasons:
- float64 either way: trace.csv prints each value's repr, and a run's outputs must not depend on
  where its trace was kept (a spilled run's trace.csv, trace.npz and metrics.json are those of the
  same run in memory, byte for byte);
- an unlinked temporary file in TMPDIR, not a file in the run folder: the trace exists before its
  folder is staged, and an unlinked file is freed by the kernel however the process ends (SIGKILL
  included), never left behind;
- column-major, read with pread into small arrays (chunks()) rather than memory-mapped: a column
  is one contiguous read, and what a reader costs is the chunk it holds, not mapped pages that
  count in the process's resident set until the kernel drops them;
- every consumer of a long trace reads it in chunks (the metrics, trace.csv, trace.npz, the Rerun
  recording in the forked child, which reads the same file through its descriptor), so none holds
  the run whole either. `signals` still gives every signal whole, memory-mapped from the file when
  spilled (for callers that look at a few samples; touching it all maps it all, file-backed).
"""

from __future__ import annotations

import csv
import errno
import os
import struct
import tempfile
import zipfile
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path

import numpy as np

from core.trace_spill import SpillFile

# the signal of the torque the actuators applied (N m, core.hardware.HardwareInterface.applied), which
# the run loop records where the hardware can tell; `tau` is the controller's command
APPLIED_TORQUE = "tau_applied"

Shape = tuple[int, ...]  # of one period's value of a signal: () a scalar, (n,) one per joint
Layout = Mapping[str, Shape]  # signals by name in the order of their values in a flat row

_CSV_ROWS_PER_CHUNK = 4096  # rows formatted at a time: writing a long trace costs no more memory than this
_NPZ_ROWS_PER_CHUNK = 1 << 16  # rows of one signal written to trace.npz at a time
# a trace larger than this is spilled to disk. Small enough that a trace just under it, with its copy
# for the .rrd child (sofntsm.trace_writer pickles a trace in memory), costs a few hundred MB at most
TRACE_MEMORY_BUDGET_BYTES = 64 * 1024**2
SPILL_BLOCK_ROWS = 4096  # periods kept in memory between two writes to the spill file
Columns = Mapping[str, tuple[int, int, Shape]]  # name -> (first column, width, shape)


class TraceSpillError(OSError):
    """The spill file could not be written (the disk full, an I/O error): the trace is cut to the periods
    complete on disk before the failed write (the message says which, where, and why, in one line).
    The run loop ends the run there as a safe stop."""


class Trace:
    """Signals by name, each an array with one row per control period (shape (length,) or
    (length, n)), all of them columns of one float64 array of n_steps rows, allocated when the first
    period is recorded: a run's trace costs n_steps x (its floats per period) x 8 bytes and nothing
    per period besides. Above memory_budget_bytes the array holds SPILL_BLOCK_ROWS periods and the
    rest is on disk in spill_folder (None: TMPDIR's; see the module's docstring); `spilled` says which.

    A period is recorded either as a mapping name -> value (record: a name first seen in a later
    period is NaN in the periods before it, a name a period lacks is NaN there) or, once the layout
    is declared, as a flat row of floats in the layout's order (record_row), the cheapest way."""

    def __init__(self, n_steps: int, memory_budget_bytes: int | None = None,
                 spill_folder: str | os.PathLike | None = None):
        self.n_steps = n_steps  # the planned length; a run that stops early is shorter
        self._budget = TRACE_MEMORY_BUDGET_BYTES if memory_budget_bytes is None else memory_budget_bytes
        self._spill_folder = spill_folder
        self._columns: dict[str, tuple[int, int, Shape]] = {}  # name -> (first column, width, shape)
        self._data = np.empty((n_steps, 0))  # all rows; spilled: the rows from _block_start on
        self._length = 0
        self._row_format: struct.Struct | None = None  # record_row's packing of one row into _data
        self._signals: tuple[int, dict[str, np.ndarray]] = (0, {})  # (for which length, views)
        self._spill: SpillFile | None = None
        self._block_start = 0  # spilled: the period of _data's first row
        self._on_disk = 0  # spilled: the periods complete in the spill file

    @property
    def length(self) -> int:
        return self._length

    @property
    def nbytes(self) -> int:
        """The bytes the trace holds in memory: its array, for n_steps rows or, spilled, a block."""
        return self._data.nbytes

    @property
    def spilled(self) -> bool:
        return self._spill is not None

    @property
    def width(self) -> int:
        """Floats per period."""
        return self._data.shape[1]

    def declare(self, layout: Layout) -> None:
        """Fix the signals (names and shapes, in the order of record_row's values) before the first
        period; a mapping recorded later may still add names."""
        if self._length:
            raise ValueError("the trace's layout is declared before its first period")
        if self._spill is not None:
            self._spill.close()
        self._columns, self._data, self._spill, self._on_disk = {}, np.empty((self.n_steps, 0)), None, 0
        self.__dict__.pop("record_row", None)  # the in-memory record_row again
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

    def _record_row_spilled(self, k: int, row: Sequence[float]) -> None:
        """record_row of a spilled trace (bound in its place, so the in-memory one pays nothing)."""
        if k != self._length or k >= self.n_steps:
            self._refuse(k)
        i = k - self._block_start
        if i == SPILL_BLOCK_ROWS:
            self._next_block()
            i = 0
        try:
            self._row_format.pack_into(self._data, i * self._row_format.size, *row)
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
        if self._spill is not None and k - self._block_start == SPILL_BLOCK_ROWS:
            self._next_block()
        row = self._data[k - self._block_start]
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
        """Columns for new signals, NaN in the periods recorded so far; spilled from the width on
        whose n_steps rows exceed the budget (a spill file that cannot be made or written: a
        TraceSpillError, the trace as it was)."""
        old_width = self._data.shape[1]
        columns, width = dict(self._columns), old_width
        for name, shape in layout.items():
            columns[name] = (width, int(np.prod(shape, dtype=int)), shape)
            width += columns[name][1]
        if self.n_steps * width * 8 <= self._budget:
            data = np.empty((self.n_steps, width))
            data[:self._length, :old_width] = self._data[:self._length]
            data[:self._length, old_width:] = np.nan
            self._columns, self._row_format, self._data = columns, struct.Struct(f"={width}d"), data
            return
        self._sync()
        old, spill = self._spill, None
        try:
            spill = SpillFile(self.n_steps, width, self._spill_folder)
            for start in range(0, self._length, SPILL_BLOCK_ROWS):  # the periods so far, then NaN in new columns
                stop = min(start + SPILL_BLOCK_ROWS, self._length)
                rows = self._data[start:stop] if old is None else old.read(range(old_width), start, stop)
                spill.write_rows(start, np.hstack([rows, np.full((stop - start, width - old_width), np.nan)]))
        except OSError as error:
            if spill is not None:
                spill.close()
            raise self._spill_error(error, "making") from error
        if old is not None:
            old.close()
        self._columns, self._row_format = columns, struct.Struct(f"={width}d")
        self._spill, self._block_start, self._on_disk = spill, self._length, self._length
        self._data = np.empty((SPILL_BLOCK_ROWS, width))
        self.record_row = self._record_row_spilled

    def _next_block(self) -> None:
        self._sync()
        self._block_start += SPILL_BLOCK_ROWS

    def _sync(self) -> None:
        """The rows of the block in memory not yet in the spill file written to it (kept in memory too).
        A write that fails cuts the trace to the periods complete on disk: a TraceSpillError."""
        if self._spill is None or self._length == self._on_disk:
            return
        try:
            self._spill.write_rows(self._on_disk, self._data[self._on_disk - self._block_start:self._length - self._block_start])
        except OSError as error:
            recorded, self._length, self._signals = self._length, self._on_disk, (-1, {})
            raise self._spill_error(error, "writing", recorded) from error
        self._on_disk = self._length

    def flush(self) -> None:
        """A spilled trace's periods so far to its file: what the run loop calls when the run ends, so
        that a full disk ends it there (TraceSpillError), not in the outputs after it."""
        self._sync()

    def _spill_error(self, error: OSError, doing: str, recorded: int | None = None) -> TraceSpillError:
        folder = Path(self._spill_folder if self._spill_folder is not None else tempfile.gettempdir()).resolve()
        where = f"{folder}{' (TMPDIR)' if self._spill_folder is None else ''}"
        mount = next((parent for parent in (folder, *folder.parents) if os.path.ismount(parent)), folder)
        code = errno.errorcode.get(error.errno, "") if error.errno else ""
        kept = f"the trace keeps its {self._length} periods so far" if recorded is None else (
            f"of {recorded} periods recorded the trace keeps the {self._length} complete on disk "
            f"(up to period {self._length - 1})")
        return TraceSpillError(f"{doing} the trace's spill file in {where}, on the file system at {mount}, failed: "
                               f"{error.strerror or error}{f' ({code})' if code else ''}; {kept}")

    def __getstate__(self) -> dict:
        """A spilled trace pickles as a reader of its periods so far, without its file: the receiving
        process attaches a descriptor of it (spill_fileno, attach_spill)."""
        if self._spill is None:
            return self.__dict__
        self._sync()
        state = {key: value for key, value in self.__dict__.items() if key != "record_row"}
        return state | {"_data": np.empty((0, self.width)), "_block_start": self._length, "_signals": (0, {}),
                        "_row_format": None,
                        "_spill": None, "_spill_shape": (self._spill.n_steps, self._spill.width)}

    def spill_fileno(self) -> int | None:
        """The spill file's descriptor (None in memory), for another process to read the trace."""
        return None if self._spill is None else self._spill.fileno()

    def attach_spill(self, fd: int) -> None:
        """The spill file of the trace this one was pickled from (its descriptor, owned from then on)."""
        self._spill = SpillFile.reopen(fd, *self.__dict__.pop("_spill_shape"))

    def _views(self, block: np.ndarray, columns: Columns) -> dict[str, np.ndarray]:
        """Each signal of `columns` as a view of block (rows x its columns)."""
        return {name: block[:, first] if shape == () else block[:, first:first + width].reshape(-1, *shape)
                for name, (first, width, shape) in columns.items()}

    @property
    def signals(self) -> dict[str, np.ndarray]:
        """Views of the periods recorded so far, by name (none before the first period); of a spilled
        trace, views of its memory-mapped file (read as touched; chunks() reads a part at a time)."""
        length, views = self._signals
        if length != self._length:
            if not self._length:
                views = {}
            elif self._spill is None:
                views = self._views(self._data[:self._length], self._columns)
            else:
                self._sync()
                mapped = self._spill.mapped()
                views = {name: np.moveaxis(mapped[first:first + width].reshape(*shape, self.n_steps)[..., :self._length],
                                           -1, 0) for name, (first, width, shape) in self._columns.items()}
            self._signals = (self._length, views)
        return views

    def chunks(self, rows: int, names: Sequence[str] | None = None, overlap: int = 0) -> Iterator[dict[str, np.ndarray]]:
        """The signals (those named, else all) over consecutive periods, `rows` at a time, each chunk
        starting `overlap` periods before its own (the last chunk's, so that differences span chunks);
        in memory, views; spilled, read from the file (only the named signals' columns), so a chunk
        costs its rows and no more."""
        columns = {name: self._columns[name] for name in (self._columns if names is None else names)}
        if not self._length or not columns:
            return
        self._sync()
        if self._spill is not None:  # the columns read, renumbered from 0 in their order
            spans = sorted({(first, width) for first, width, _ in columns.values()})
            read = [c for first, width in spans for c in range(first, first + width)]
            at = {c: i for i, c in enumerate(read)}
            local = {name: (at[first], width, shape) for name, (first, width, shape) in columns.items()}
        for start in range(0, self._length, rows):
            first_row, stop = max(0, start - overlap), min(start + rows, self._length)
            if self._spill is None:
                yield self._views(self._data[first_row:stop], columns)
            else:
                yield self._views(self._spill.read(read, first_row, stop), local)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]

    def __contains__(self, name: str) -> bool:
        return name in self._columns and self._length > 0

    def names(self) -> list[str]:
        return list(self._columns) if self._length else []

    def shapes(self) -> dict[str, Shape]:
        """Each signal's shape in one period (() a scalar, (n,) per joint)."""
        return {name: shape for name, (_, _, shape) in self._columns.items()}

    def columns(self) -> dict[str, np.ndarray]:
        """Flat columns, one per scalar: a per-joint signal "q" becomes "q1", "q2", ..."""
        return flat_columns(self.signals)

    def write_npz(self, path: Path) -> None:
        """Every signal with its shape, by name (numpy.load reads it back), as numpy.savez writes it
        but a chunk of rows at a time; never half-written."""
        partial = path.with_name(path.name + ".partial")
        with zipfile.ZipFile(partial, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as archive:
            for name, shape in (self.shapes().items() if self._length else ()):
                with archive.open(name + ".npy", "w", force_zip64=True) as member:
                    header = {"descr": np.lib.format.dtype_to_descr(np.dtype(np.float64)), "fortran_order": False,
                              "shape": (self._length, *shape)}
                    np.lib.format.write_array_header_1_0(member, header)
                    for chunk in self.chunks(_NPZ_ROWS_PER_CHUNK, [name]):
                        member.write(np.ascontiguousarray(chunk[name]).data)
        os.replace(partial, path)

    def write_csv(self, path: Path) -> None:
        """Written to a temporary file and moved into place: never half-written."""
        partial = path.with_name(path.name + ".partial")
        with open(partial, "w", newline="") as out:
            writer = csv.writer(out)
            writer.writerow(flat_names(self.shapes()) if self._length else [])
            for chunk in self.chunks(_CSV_ROWS_PER_CHUNK):
                columns = list(flat_columns(chunk).values())
                # the rows as csv.writer writes floats (repr, never quoted, "\r\n"), joined here: 2x faster
                out.write("".join(",".join(map(repr, row)) + "\r\n" for row in np.column_stack(columns).tolist()))
        os.replace(partial, path)


def flat_names(shapes: Mapping[str, Shape]) -> list[str]:
    """The flat columns' names (see flat_columns) of signals of these shapes."""
    return [name if shape == () else f"{name}{j + 1}" for name, shape in shapes.items()
            for j in range(1 if shape == () else shape[0])]


def flat_columns(signals: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Flat columns, one per scalar: a per-joint signal "q" becomes "q1", "q2", ..."""
    flat = {}
    for name, values in signals.items():
        if values.ndim == 1:
            flat[name] = values
        else:
            for j in range(values.shape[1]):
                flat[f"{name}{j + 1}"] = values[:, j]
    return flat
