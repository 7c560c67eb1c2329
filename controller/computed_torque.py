"""Computed-torque PD on the nominal model, the reference point users expect:

    tau = M0(q) (qd'' - Kd e' - Kp e) + C0(q, q') q' + G0(q)

With an exact model and no disturbance the error obeys e'' + Kd e' + Kp e = 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller import validation
from controller.model import RobotModel
from controller.reference import Reference
from controller.tracking import LastSignals, TorqueClamp, TrackingController


@dataclass(frozen=True)
class ComputedTorqueOptions:
    """kp (1/s^2), kd (1/s): per-joint diagonals; the defaults give each joint a critically
    damped error with natural frequency 10 rad/s. torque_limit: N m per joint, () none."""

    kp: tuple[float, ...] = (100.0, 100.0)
    kd: tuple[float, ...] = (20.0, 20.0)
    torque_limit: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        for name in ("kp", "kd", "torque_limit"):
            object.__setattr__(self, name, validation.float_tuple(name, getattr(self, name)))


class ComputedTorque(LastSignals, TrackingController):
    """signals(): e (rad), edot (rad/s), tau (N m), each shape (n,)."""

    def __init__(
        self,
        model: RobotModel,
        reference: Reference,
        options: ComputedTorqueOptions = ComputedTorqueOptions(),
        period_s: float = 1e-3,
    ):
        super().__init__(model, reference, options, period_s)
        n = self.n_joints
        self._kp = np.array(validation.per_joint("kp", options.kp, n))
        self._kd = np.array(validation.per_joint("kd", options.kd, n))
        self._clamp = TorqueClamp(options.torque_limit, n)
        self._last: dict[str, np.ndarray] = {}

    def reset(self, t0: float, q0: np.ndarray, qdot0: np.ndarray) -> None:
        self._last = {}

    def step(self, t: float, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        ref = self.reference(t)
        e, edot = q - ref.q, qdot - ref.qd
        command = ref.qdd - self._kd * edot - self._kp * e
        tau = self._clamp(self.model.M(q) @ command + self.model.h(q, qdot))
        self._last = dict(e=e, edot=edot)  # tau is what step returns: the loop records it
        return tau
