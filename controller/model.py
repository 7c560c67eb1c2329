"""What the control laws need to know of a robot's (nominal) rigid-body dynamics.

    M(q) q'' + C(q, q') q' + G(q) = tau          (paper eq. 1 without uncertainty)

All arrays are float, q in rad, q' in rad/s, q'' in rad/s^2, torques in N m.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class RobotModel(Protocol):
    n_joints: int

    def M(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia matrix (n, n), kg m^2, symmetric positive definite."""
        ...

    def C(self, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """Coriolis/centripetal matrix (n, n), N m s/rad, with dM/dt = C + C^T."""
        ...

    def G(self, q: np.ndarray) -> np.ndarray:
        """Gravity torque (n,), N m."""
        ...

    def h(self, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """Bias torque C(q, q') q' + G(q) (n,), N m."""
        ...

    def M_dot(self, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """dM/dt along the motion (n, n), kg m^2/s."""
        ...

    def h_dot(self, q: np.ndarray, qdot: np.ndarray, qddot: np.ndarray) -> np.ndarray:
        """d/dt (C q' + G) along the motion (n,), N m/s."""
        ...

    def joint_positions(self, q: np.ndarray) -> np.ndarray:
        """The chain's points for q (n,) or for samples q (m, n), m, in the base frame: (n + 1, 3)
        or (m, n + 1, 3), from the base through the joints to the flange (where the payload sits).
        A planar arm keeps z = 0."""
        ...


class FloatTerms(Protocol):
    """An optional capability of a RobotModel: every term one control step needs, on plain floats,
    which spares the controllers numpy's per-call cost (several times the arithmetic at n = 2)."""

    n_joints: int

    def terms(self, q: list[float], qdot: list[float], qddot: list[float]) -> tuple[float, ...]:
        """M, h, dM/dt and dh/dt at one state, flat: M's upper triangle row by row (n (n + 1) / 2
        values), h (n), dM/dt's upper triangle, dh/dt (n); units as in RobotModel."""
        ...


class DynamicsTerms(Protocol):
    """An optional capability of a RobotModel: M, h, dM/dt and dh/dt at one state from one call, and
    solves with that M, for a model whose terms share their work (one Pinocchio pass gives all four,
    and a factorisation that knows the chain's structure beats a dense solve)."""

    n_joints: int

    def dynamics_terms(
        self, q: np.ndarray, qdot: np.ndarray, qddot: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """M(q), h(q, q'), dM/dt and dh/dt(q, q', q''), as the RobotModel methods of those names give
        them. The arrays may be the model's own buffers, overwritten by its next call: copy what you
        keep across calls."""
        ...

    def solve_inertia(self, rhs: np.ndarray) -> np.ndarray:
        """x with M x = rhs (n,), M that of the last dynamics_terms call."""
        ...
