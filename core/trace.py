"""The trace of one run: every signal at every control period."""

from __future__ import annotations

import csv
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

# the signal of the torque the actuators applied (N m, core.hardware.HardwareInterface.applied), which
# the run loop records where the hardware can tell; `tau` is the controller's command
APPLIED_TORQUE = "tau_applied"


class Trace:
    """Signals by name, each an array with one row per control period (shape (length,) or
    (length, n)). Signals need no declaration: whatever a period records is kept. Rows are kept as
    recorded (the values are fresh arrays each period) and stacked into arrays on first access, which
    costs less per period than writing into preallocated arrays."""

    def __init__(self, n_steps: int):
        self.n_steps = n_steps  # the planned length; a run that stops early is shorter
        self._rows: list[Mapping[str, float | np.ndarray]] = []
        self._signals: dict[str, np.ndarray] | None = None

    @property
    def length(self) -> int:
        return len(self._rows)

    def record(self, k: int, values: Mapping[str, float | np.ndarray]) -> None:
        if k != len(self._rows):
            raise ValueError(f"period {k} recorded after period {len(self._rows) - 1}")
        self._rows.append(values)
        self._signals = None

    @property
    def signals(self) -> dict[str, np.ndarray]:
        if self._signals is None:
            names = dict.fromkeys(name for row in self._rows[:1] for name in row)
            for row in self._rows[1:]:
                names.update(dict.fromkeys(row))
            nan = float("nan")
            self._signals = {
                name: np.array([row.get(name, nan) for row in self._rows], dtype=float) for name in names
            }
        return self._signals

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
        columns = self.columns()
        partial = path.with_name(path.name + ".partial")
        with open(partial, "w", newline="") as out:
            writer = csv.writer(out)
            writer.writerow(columns)
            writer.writerows(np.column_stack(list(columns.values())).tolist() if columns else [])
        os.replace(partial, path)
