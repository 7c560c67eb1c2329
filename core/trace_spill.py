"""A long run's trace on disk instead of in memory: one float64 file, column-major (column c holds
periods 0 .. n_steps-1 at offset c x n_steps x 8 bytes), so one signal over the whole run is one
contiguous read, and a block of periods is written as one write per column.

The file is an unlinked temporary file (tempfile.TemporaryFile: O_TMPFILE on Linux, never named; on
other systems named and unlinked at once) in `folder` (TMPDIR or the system's by default): closed or
killed, even by SIGKILL, the process leaves nothing behind, and the kernel frees the disk space.
It is sized for n_steps periods when created (sparse: disk space as rows are written), so that it can
be memory-mapped whole for views of every signal (SpillFile.mapped). On a tmpfs TMPDIR the file's
pages are RAM (shared memory): point TMPDIR at a disk for long runs there.

Another process may read it: send it the descriptor (SpillFile.fileno, e.g. with
multiprocessing.reduction.send_handle) and open a SpillFile.reopen there."""

from __future__ import annotations

import errno
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

_ITEM = 8  # bytes of one float64


class SpillFile:
    """n_steps x width float64 values on disk, column-major; rows written and read in blocks."""

    def __init__(self, n_steps: int, width: int, folder: str | os.PathLike | None = None,
                 *, _file=None):
        self.n_steps, self.width = n_steps, width
        if _file is None:
            _file = tempfile.TemporaryFile(dir=None if folder is None else Path(folder))
            os.ftruncate(_file.fileno(), n_steps * width * _ITEM)
        self._file = _file
        self._mapped: np.memmap | None = None

    @classmethod
    def reopen(cls, fd: int, n_steps: int, width: int) -> "SpillFile":
        """The spill file another process created, from a descriptor of it (owned from then on)."""
        return cls(n_steps, width, _file=os.fdopen(fd, "rb", buffering=0))

    def fileno(self) -> int:
        return self._file.fileno()

    def close(self) -> None:
        self._mapped = None
        self._file.close()

    def _offset(self, column: int, row: int) -> int:
        return (column * self.n_steps + row) * _ITEM

    def write_rows(self, first_row: int, rows: np.ndarray) -> None:
        """rows: shape (m, width), periods first_row .. first_row + m - 1. An OSError (ENOSPC, EIO) may
        leave some of the columns written: the rows are complete on disk only if this returns."""
        by_column = np.ascontiguousarray(rows.T)
        for c in range(self.width):
            self._write_at(by_column[c], self._offset(c, first_row))

    def _write_at(self, values: np.ndarray, offset: int) -> None:
        """All of values' bytes at offset: a short write (the disk filling up mid-write) is retried
        for the rest, and one that writes nothing is ENOSPC."""
        written = os.pwrite(self._file.fileno(), values, offset)
        if written == values.nbytes:
            return
        rest = memoryview(values).cast("B")[written:]
        while rest:
            offset += written
            written = os.pwrite(self._file.fileno(), rest, offset)
            if not written:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            rest = rest[written:]

    def read(self, columns: Sequence[int], start: int, stop: int) -> np.ndarray:
        """Periods start .. stop - 1 of the given columns, shape (stop - start, len(columns)), read into
        memory (not mapped: what it costs is this array, and only while it is kept)."""
        block = np.empty((len(columns), stop - start))
        fd = self._file.fileno()
        for i, c in enumerate(columns):
            if os.preadv(fd, [block[i]], self._offset(c, start)) != block[i].nbytes:
                raise OSError(f"the trace's spill file is short at column {c}, period {start}")
        return block.T

    def mapped(self) -> np.ndarray:
        """The whole file memory-mapped read-only, shape (width, n_steps): pages are read as they are
        touched and count as the process's file-backed memory (RssFile), which the kernel may drop."""
        if self._mapped is None:
            self._mapped = np.memmap(self._file, dtype=np.float64, mode="r", shape=(self.width, self.n_steps))
        return self._mapped
