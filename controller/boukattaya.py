"""Adaptive nonsingular fast terminal sliding mode control of Boukattaya et al., as
restated by Yi & Zhai (2019), eq. (25), one of the paper's two baselines:

    s      = e + k1 sig^eta1(e) + k2 sig^eta2(e')
    tau    = tau_eq + tau_au
    tau_eq = M0 qd'' + C0 q' + G0 - M0 (1/(eta2 k2)) |e'|^(2-eta2) (1 + eta1 k1 |e|^(eta1-1)) sign(e')
    tau_au = -M0 (k s + (a0 + a1 ||q|| + a2 ||q'||^2 + xi) sign(s))
    a_i'   = lambda_i ||s|| ||e'||^(eta2-1) (1, ||q||, ||q'||^2)_i

sign() is the true sign function, so tau switches at the sampling rate (the chattering
the paper reports). The adaptive gains advance by forward Euler at the control period.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller import validation
from controller.model import RobotModel
from controller.reference import Reference
from controller.terminal_sliding import sig
from controller.tracking import LastSignals, TorqueClamp, TrackingController


@dataclass(frozen=True)
class BoukattayaOptions:
    """Table 3 defaults. 1 < eta2 < 2 and eta1 > eta2; k1, k2, k (1/s), xi, lambda0-2 > 0.
    a0_hat_initial..a2_hat_initial: a_hat_i(0) >= 0. torque_limit: N m per joint, () none."""

    eta1: float = 2.0
    eta2: float = 5.0 / 3.0
    k1: float = 1.0
    k2: float = 1.0
    k: float = 50.0
    xi: float = 0.5
    lambda0: float = 1.0
    lambda1: float = 1.0
    lambda2: float = 1.0
    a0_hat_initial: float = 0.0
    a1_hat_initial: float = 0.0
    a2_hat_initial: float = 0.0
    torque_limit: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if not 1.0 < self.eta2 < 2.0:
            raise ValueError(f"eta2 must lie in (1, 2), got {self.eta2!r}")
        if not self.eta1 > self.eta2:
            raise ValueError(f"eta1 must exceed eta2 = {self.eta2!r}, got {self.eta1!r}")
        for name in ("k1", "k2", "k", "xi", "lambda0", "lambda1", "lambda2"):
            validation.positive(name, getattr(self, name))
        for name in ("a0_hat_initial", "a1_hat_initial", "a2_hat_initial"):
            validation.non_negative(name, getattr(self, name))
        object.__setattr__(self, "torque_limit",
                           validation.float_tuple("torque_limit", self.torque_limit))


class Boukattaya(LastSignals, TrackingController):
    """signals(), shape (n,) unless noted: e (rad), edot (rad/s), s of (25) (a sum of
    rad, rad^eta1 and (rad/s)^eta2 terms), a_hat (3,) as used in this step, tau_eq,
    tau_au, tau (N m)."""

    def __init__(
        self,
        model: RobotModel,
        reference: Reference,
        options: BoukattayaOptions = BoukattayaOptions(),
        period_s: float = 1e-3,
    ):
        super().__init__(model, reference, options, period_s)
        self._clamp = TorqueClamp(options.torque_limit, self.n_joints)
        self._lambdas = np.array([options.lambda0, options.lambda1, options.lambda2])
        self._a_hat = np.zeros(3)
        self._last: dict[str, np.ndarray] = {}

    def reset(self, t0: float, q0: np.ndarray, qdot0: np.ndarray) -> None:
        o = self.options
        self._a_hat = np.array([o.a0_hat_initial, o.a1_hat_initial, o.a2_hat_initial])
        self._last = {}

    def step(self, t: float, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        o = self.options
        ref = self.reference(t)
        e, edot = q - ref.q, qdot - ref.qd
        s = e + o.k1 * sig(e, o.eta1) + o.k2 * sig(edot, o.eta2)
        inertia = self.model.M(q)
        # |e'|^(2 - eta2) sign(e'): the exponent is positive, so e' = 0 gives 0, not 0 * inf.
        eddot_eq = (
            -np.abs(edot) ** (2.0 - o.eta2) * (1.0 + o.eta1 * o.k1 * np.abs(e) ** (o.eta1 - 1.0))
            * np.sign(edot) / (o.eta2 * o.k2)
        )
        tau_eq = inertia @ (ref.qdd + eddot_eq) + self.model.h(q, qdot)
        norm_q, qdot_sq = float(np.linalg.norm(q)), float(qdot @ qdot)
        a_hat = self._a_hat
        bound = a_hat[0] + a_hat[1] * norm_q + a_hat[2] * qdot_sq + o.xi
        tau_au = -inertia @ (o.k * s + bound * np.sign(s))
        tau = self._clamp(tau_eq + tau_au)

        drive = float(np.linalg.norm(s)) * float(np.linalg.norm(edot)) ** (o.eta2 - 1.0)
        self._a_hat = a_hat + self.period_s * self._lambdas * drive * np.array([1.0, norm_q, qdot_sq])
        self._last = dict(e=e, edot=edot, s=s, a_hat=a_hat, tau_eq=tau_eq, tau_au=tau_au)
        return tau
