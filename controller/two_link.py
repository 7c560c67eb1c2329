"""The paper's planar two-link arm, analytic (Yi & Zhai 2019, eq. 22).

Point masses m1, m2 at the link ends (distances l1, l2 from the joints) plus the rotor
inertias J1, J2, each felt only by its own joint. q = 0 is horizontal (G uses cos q1),
gravity g acts in the arm's plane. No friction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import numpy as np


class _Coefficients(NamedTuple):
    """The constant factors of eq. 22, each the leading part of its product or sum as the terms
    below evaluate it (so that taking it precomputed changes no bit of the result)."""

    a: float  # m2 l1 l2
    two_a: float  # 2 m2 l1 l2
    b: float  # m2 l2^2
    m11_rest: float  # (m1 + m2) l1^2 + m2 l2^2, M11 less its cos q2 term and J1
    m22: float  # m2 l2^2 + J2
    J1: float
    g1: float  # (m1 + m2) l1 g, the factor of cos q1 in G1
    g2: float  # m2 l2 g, the factor of cos(q1 + q2) in G1 and G2


@dataclass(frozen=True)
class TwoLinkArm:
    m1: float  # kg, point mass at the end of link 1
    m2: float  # kg, point mass at the end of link 2 (the payload end)
    l1: float  # m
    l2: float  # m
    J1: float  # kg m^2, rotor inertia of joint 1
    J2: float  # kg m^2, rotor inertia of joint 2
    g: float = 9.81  # m/s^2

    n_joints: ClassVar[int] = 2

    def __post_init__(self) -> None:  # _k: not a field, so not in eq, hash, repr or asdict
        a = self.m2 * self.l1 * self.l2
        b = self.m2 * self.l2 * self.l2
        object.__setattr__(self, "_k", _Coefficients(
            a=a, two_a=2.0 * a, b=b, m11_rest=(self.m1 + self.m2) * self.l1 * self.l1 + b, m22=b + self.J2,
            J1=self.J1, g1=(self.m1 + self.m2) * self.l1 * self.g, g2=self.m2 * self.l2 * self.g,
        ))

    @classmethod
    def paper_nominal(cls) -> TwoLinkArm:
        """Table 1's nominal model, the one the controllers know (m1 = 0.4, m2 = 1.2 kg)."""
        return cls(m1=0.4, m2=1.2, l1=1.0, l2=0.85, J1=5.0, J2=5.0, g=9.81)

    # Each term of eq. 22 once, on plain floats or whole arrays (scripts/paper_motions.py); the array
    # methods take theirs from here, terms() all of them fused in one pass.
    def _inertia(self, c2: float) -> tuple[float, float, float]:
        a = self.m2 * self.l1 * self.l2
        b = self.m2 * self.l2 * self.l2
        m11 = (self.m1 + self.m2) * self.l1 * self.l1 + b + 2.0 * a * c2 + self.J1
        return m11, b + a * c2, b + self.J2

    def _gravity(self, c1: float, c12: float) -> tuple[float, float]:
        g2 = self.m2 * self.l2 * self.g * c12
        return (self.m1 + self.m2) * self.l1 * self.g * c1 + g2, g2

    def _coriolis_times_qdot(self, s2: float, qd1: float, qd2: float) -> tuple[float, float]:
        a_s2 = self.m2 * self.l1 * self.l2 * s2
        return -a_s2 * (2.0 * qd1 + qd2) * qd2, a_s2 * qd1 * qd1

    def _inertia_rate(self, s2: float, qd2: float) -> tuple[float, float, float]:
        # dM/dt; M depends on q2 only, through cos q2.
        a_s2_qd2 = self.m2 * self.l1 * self.l2 * s2 * qd2
        return -2.0 * a_s2_qd2, -a_s2_qd2, 0.0

    def _bias_rate(
        self, s1: float, c2: float, s2: float, s12: float,
        qd1: float, qd2: float, qdd1: float, qdd2: float,
    ) -> tuple[float, float]:
        # d/dt (C q' + G), differentiating the two functions above.
        a = self.m2 * self.l1 * self.l2
        g12 = self.m2 * self.l2 * self.g * s12 * (qd1 + qd2)
        hd1 = (
            -a * c2 * qd2 * (2.0 * qd1 + qd2) * qd2
            - 2.0 * a * s2 * (qdd1 * qd2 + qd1 * qdd2 + qd2 * qdd2)
            - (self.m1 + self.m2) * self.l1 * self.g * s1 * qd1
            - g12
        )
        hd2 = a * c2 * qd2 * qd1 * qd1 + 2.0 * a * s2 * qd1 * qdd1 - g12
        return hd1, hd2

    def M(self, q: np.ndarray) -> np.ndarray:
        m11, m12, m22 = self._inertia(math.cos(q[1]))
        return np.array([[m11, m12], [m12, m22]])

    def C(self, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        a_s2 = self.m2 * self.l1 * self.l2 * math.sin(q[1])
        qd1, qd2 = float(qdot[0]), float(qdot[1])
        return np.array([[-a_s2 * qd2, -a_s2 * (qd1 + qd2)], [a_s2 * qd1, 0.0]])

    def G(self, q: np.ndarray) -> np.ndarray:
        return np.array(self._gravity(math.cos(q[0]), math.cos(q[0] + q[1])))

    def h(self, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        q1, q2, qd1, qd2 = float(q[0]), float(q[1]), float(qdot[0]), float(qdot[1])
        c1, c2 = self._coriolis_times_qdot(math.sin(q2), qd1, qd2)
        g1, g2 = self._gravity(math.cos(q1), math.cos(q1 + q2))
        return np.array([c1 + g1, c2 + g2])

    def M_dot(self, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        md11, md12, md22 = self._inertia_rate(math.sin(q[1]), float(qdot[1]))
        return np.array([[md11, md12], [md12, md22]])

    def h_dot(self, q: np.ndarray, qdot: np.ndarray, qddot: np.ndarray) -> np.ndarray:
        q1, q2 = float(q[0]), float(q[1])
        return np.array(self._bias_rate(
            math.sin(q1), math.cos(q2), math.sin(q2), math.sin(q1 + q2),
            float(qdot[0]), float(qdot[1]), float(qddot[0]), float(qddot[1]),
        ))

    def terms(self, q: list[float], qdot: list[float], qddot: list[float]) -> tuple[float, ...]:
        """M, h, dM/dt and dh/dt at one state as plain floats (controller.model.FloatTerms):
        (m11, m12, m22, h1, h2, md11, md12, md22, hd1, hd2): the helpers above fused in one pass on
        the precomputed coefficients, each operation in the helpers' order (the same bits)."""
        a, two_a, b, m11_rest, m22, J1, g1, g2 = self._k
        q1, q2 = q
        qd1, qd2 = qdot
        qdd1, qdd2 = qddot
        s2, c2 = math.sin(q2), math.cos(q2)
        q12 = q1 + q2
        a_s2, a_c2, two_a_s2 = a * s2, a * c2, two_a * s2  # the factors M, C q', dM/dt and dh/dt share
        gravity2 = g2 * math.cos(q12)  # m2 l2 g cos(q1 + q2), in G1 and G2
        a_s2_qd2 = a_s2 * qd2  # -dM12/dt: M depends on q2 only, through cos q2
        # d/dt of the gravity term shared by G1 and G2
        gravity12_rate = g2 * math.sin(q12) * (qd1 + qd2)
        return (
            m11_rest + two_a * c2 + J1,  # M11
            b + a_c2,  # M12 = M21
            m22,  # M22
            -a_s2 * (2.0 * qd1 + qd2) * qd2 + (g1 * math.cos(q1) + gravity2),  # h1 = (C q')1 + G1
            a_s2 * qd1 * qd1 + gravity2,  # h2 = (C q')2 + G2
            -2.0 * a_s2_qd2, -a_s2_qd2, 0.0,  # dM11/dt, dM12/dt, dM22/dt
            (  # dh1/dt
                -a_c2 * qd2 * (2.0 * qd1 + qd2) * qd2
                - two_a_s2 * (qdd1 * qd2 + qd1 * qdd2 + qd2 * qdd2)
                - g1 * math.sin(q1) * qd1
                - gravity12_rate
            ),
            a_c2 * qd2 * qd1 * qd1 + two_a_s2 * qd1 * qdd1 - gravity12_rate,  # dh2/dt
        )

    def joint_positions(self, q: np.ndarray) -> np.ndarray:
        """Base (joint 1), elbow (joint 2) and tip (m2) for q (2,) or samples (m, 2), m: (3, 3) or
        (m, 3, 3), in the arm's plane (z = 0), x along q = 0, q1 from the x-axis, q2 relative to link 1."""
        q = np.asarray(q, dtype=float)
        q1, q12 = q[..., 0], q[..., 0] + q[..., 1]
        points = np.zeros(q.shape[:-1] + (3, 3))
        points[..., 1, 0], points[..., 1, 1] = self.l1 * np.cos(q1), self.l1 * np.sin(q1)
        points[..., 2, 0] = points[..., 1, 0] + self.l2 * np.cos(q12)
        points[..., 2, 1] = points[..., 1, 1] + self.l2 * np.sin(q12)
        return points

