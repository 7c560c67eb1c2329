"""Joint-acceleration estimates from measured joint velocities, one update per period.

A drive reports position and velocity, never acceleration; the SOFNTSM law needs
q'' (in e'', hence s' and sigma, and in dh/dt).
"""

from __future__ import annotations

import math
from typing import Literal, Protocol

import numpy as np

EstimatorName = Literal["backward_difference", "levant"]


class AccelerationEstimator(Protocol):
    def reset(self, qdot0: np.ndarray) -> None:
        """Start from the measured velocity qdot0 (rad/s), acceleration estimate 0."""
        ...

    def update(self, qdot: np.ndarray) -> np.ndarray:
        """The acceleration estimate (rad/s^2) after the next velocity sample (rad/s)."""
        ...


class BackwardDifference:
    """(q'_k - q'_{k-1}) / dt, optionally through a first-order low-pass filter of time
    constant time_constant_s (s; 0 = none), discretised by backward Euler so it is
    stable for any period. The plain difference lags by half a period."""

    def __init__(self, period_s: float, time_constant_s: float = 0.0):
        self.period_s = period_s
        self.time_constant_s = time_constant_s
        self._blend = period_s / (time_constant_s + period_s)
        self._previous: list[float] = []
        self._estimate: list[float] = []

    def reset(self, qdot0: np.ndarray) -> None:
        self._previous = np.ravel(np.asarray(qdot0, dtype=float)).tolist()
        self._estimate = [0.0] * len(self._previous)

    def update(self, qdot: np.ndarray) -> np.ndarray:
        qdot = np.asarray(qdot, dtype=float)
        return np.array(self.update_floats(qdot.ravel().tolist())).reshape(qdot.shape)

    def update_floats(self, qdot: list[float]) -> list[float]:
        """update() on plain floats, one per joint (what a controller on floats calls)."""
        dt, previous = self.period_s, self._previous
        if len(qdot) == 2:  # unrolled: at two joints a comprehension costs more than the arithmetic
            difference = [(qdot[0] - previous[0]) / dt, (qdot[1] - previous[1]) / dt]
        else:
            difference = [(x - x_previous) / dt for x, x_previous in zip(qdot, previous)]
        self._previous = qdot
        if self.time_constant_s:
            blend = self._blend
            self._estimate = [y + blend * (d - y) for y, d in zip(self._estimate, difference)]
        else:
            self._estimate = difference
        return self._estimate


class LevantDifferentiator:
    """Levant's first-order robust exact differentiator on the measured velocity f = q'
    (A. Levant, "Robust exact differentiation via sliding mode technique", Automatica
    34(3), 1998; parameters as recommended there and in Int. J. Control 76(9/10), 2003):

        z0' = -1.5 L^(1/2) |z0 - f|^(1/2) sign(z0 - f) + z1
        z1' = -1.1 L sign(z0 - f)

    z1 converges in finite time to f' = q'' if |f''| = |q'''| <= L (rad/s^3). Explicit
    Euler at the control period; z1 is continuous, its increments are 1.1 L dt, so the
    estimate carries a ripple of that order and an error growing with L dt and with noise.

    In a closed loop L must also bound q''' during the transient, where the controller
    itself makes it large: below that, z1 is rate-limited, lags, and the loop can go
    unstable. On the paper's scenario at 1 kHz, L = 200 diverges when SOFNTSM starts
    from the static-equivalent torque; L = 500 (SOFNTSM's default) is stable and tracks to
    about 1e-3 rad; larger L tracks worse (the ripple enters sigma directly). Levant's
    second-order differentiator does not help there: it needs |q''''| bounded, and
    sign(sigma) in tau' makes q'''' impulsive.
    """

    def __init__(self, period_s: float, lipschitz: float):
        self.period_s = period_s
        self.lipschitz = lipschitz
        self._gain0 = 1.5 * math.sqrt(lipschitz)
        self._gain1 = 1.1 * lipschitz
        self._z0 = np.zeros(0)
        self._z1 = np.zeros(0)

    def reset(self, qdot0: np.ndarray) -> None:
        self._z0 = np.array(qdot0, dtype=float)
        self._z1 = np.zeros_like(self._z0)

    def update(self, qdot: np.ndarray) -> np.ndarray:
        error = self._z0 - qdot
        direction = np.sign(error)
        z0_rate = self._z1 - self._gain0 * np.sqrt(np.abs(error)) * direction
        self._z0 = self._z0 + self.period_s * z0_rate
        self._z1 = self._z1 - (self.period_s * self._gain1) * direction
        return self._z1


def make_acceleration_estimator(
    name: EstimatorName, period_s: float, *, filter_time_constant_s: float, levant_lipschitz: float
) -> AccelerationEstimator:
    if name == "backward_difference":
        return BackwardDifference(period_s, filter_time_constant_s)
    if name == "levant":
        return LevantDifferentiator(period_s, levant_lipschitz)
    raise ValueError(f"unknown acceleration estimator {name!r}")
