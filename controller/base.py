"""The narrow interface every joint-torque controller offers to the run loop."""

from __future__ import annotations

from typing import Protocol

import numpy as np


class Controller(Protocol):
    """A discrete-time joint-torque controller.

    The run loop calls ``reset`` once, then ``step`` exactly once per period with
    t = t0 + k * period_s. A controller sees only measured joint positions and
    velocities (a drive reports no acceleration) and never reads a clock.

    Optional, for the run loop's cheapest recording: signal_layout() (signals()' names and shapes,
    fixed from reset() on) and signal_row() (the last step's signals as one flat list of floats in
    that order, each per-joint signal in joint order); without them the loop flattens signals().
    """

    n_joints: int
    period_s: float  # control period (s)

    def reset(self, t0: float, q0: np.ndarray, qdot0: np.ndarray) -> None:
        """Start over at time t0 (s) from the measured state q0 (rad), qdot0 (rad/s)."""
        ...

    def step(self, t: float, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """Joint torques (N m, shape (n,)) to apply from time t (s) on, given the
        measured q (rad) and qdot (rad/s) at t."""
        ...

    def signals(self) -> dict[str, np.ndarray]:
        """Internal signals of the last step, by name, for traces (units in each
        controller's docstring). Arrays are copies the caller may keep."""
        ...
