"""The reference trajectory a controller tracks (the interface; concrete references live elsewhere)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple, Protocol

import numpy as np


class ReferenceSample(NamedTuple):
    """Desired joint motion at one instant, each a shape-(n,) float array."""

    q: np.ndarray  # rad
    qd: np.ndarray  # rad/s
    qdd: np.ndarray  # rad/s^2
    qddd: np.ndarray  # rad/s^3


class Reference(Protocol):
    """A desired joint trajectory with its first three time derivatives."""

    n_joints: int

    def __call__(self, t: float) -> ReferenceSample:
        """The desired motion at time t (s)."""
        ...


class FloatSamples(Protocol):
    """An optional capability of a Reference: its samples as plain floats, which spares a
    controller numpy's per-call cost (core.loop.GridReference offers it)."""

    def sample_floats(self, t: float) -> tuple[Sequence[float], Sequence[float], Sequence[float], Sequence[float]]:
        """(q, qd, qdd, qddd) at time t (s), each one float per joint (GridReference: tuples); not to be changed."""
        ...
