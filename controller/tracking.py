"""Small pieces every control law here shares."""

from __future__ import annotations

import numpy as np

from controller import validation
from controller.model import RobotModel
from controller.reference import Reference


class TrackingController:
    """What every controller here holds: its nominal model, the reference it tracks, its options and
    its fixed period (s). The model and the reference must agree on the joint count."""

    def __init__(self, model: RobotModel, reference: Reference, options: object, period_s: float):
        validation.positive("period_s", period_s)
        if reference.n_joints != model.n_joints:
            raise ValueError(
                f"reference has {reference.n_joints} joints, the model has {model.n_joints}"
            )
        self.n_joints = model.n_joints
        self.period_s = period_s
        self.model = model
        self.reference = reference
        self.options = options


class TorqueClamp:
    """Symmetric per-joint torque limits (N m); no limit for the empty tuple."""

    def __init__(self, torque_limit: tuple[float, ...], n_joints: int):
        limits = validation.torque_limits(torque_limit, n_joints)
        self._limit = None if limits is None else np.array(limits)

    def __call__(self, tau: np.ndarray) -> np.ndarray:
        return tau if self._limit is None else np.clip(tau, -self._limit, self._limit)


class LastSignals:
    """signals() and its flat row (the Controller protocol's optional signal_layout, signal_row)
    from the arrays of the last step a controller keeps in self._last, by name."""

    _last: dict[str, np.ndarray]

    def signals(self) -> dict[str, np.ndarray]:
        return {name: np.array(value) for name, value in self._last.items()}

    def signal_layout(self) -> dict[str, tuple[int, ...]]:
        return {name: np.shape(value) for name, value in self._last.items()}

    def signal_row(self) -> list[float]:
        row = []
        for value in self._last.values():
            row += value.tolist()
        return row
