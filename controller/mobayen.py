"""Adaptive super-twisting global nonlinear sliding mode control of Mobayen et al., as
restated by Yi & Zhai (2019), eq. (26), the paper's other baseline:

    r      = e' + lam e
    s      = H (r(t) - r(0) e^(-upsilon t))             (global: s(0) = 0)
    tau_eq = M0 qd'' + C0 q' + G0 - M0 (lam e' + upsilon r(0) e^(-upsilon t))
    tau_au = -M0 (k w + mu0 |w|^0.5 sign(w) + upsilon_a)
    upsilon_a' = Gamma_hat sign(w),   Gamma_hat' = kappa ||w||,   w = "s H^T"

"s H^T" is ambiguous (see MobayenOptions.sliding). t counts from reset(t0). The
integral states upsilon_a, Gamma_hat advance by forward Euler at the control period.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from controller import validation
from controller.model import RobotModel
from controller.reference import Reference
from controller.terminal_sliding import sig
from controller.tracking import LastSignals, TorqueClamp, TrackingController

SlidingReading = Literal["per_joint", "scalar"]


@dataclass(frozen=True)
class MobayenOptions:
    """Table 3 defaults. H: the row vector, one weight per joint; lam (1/s), upsilon (1/s),
    k (1/s), mu0, kappa > 0; gamma_hat_initial: Gamma_hat(0) >= 0.
    sliding: how "s H^T" is read, with rho = r - r(0) e^(-upsilon t):
      "per_joint" (default): one sliding variable per joint, w = diag(H) rho. Every joint
          gets feedback, which is what the paper's comparison figures show.
      "scalar": literally, s = H rho is one scalar and w = s H^T = H^T H rho; the error
          component orthogonal to H gets no feedback at all.
    torque_limit: N m per joint, () none."""

    H: tuple[float, ...] = (1.3, 1.2)
    lam: float = 30.0
    upsilon: float = 4.0
    k: float = 50.0
    mu0: float = 5.0
    kappa: float = 1.0
    gamma_hat_initial: float = 0.0
    sliding: SlidingReading = "per_joint"
    torque_limit: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        for name in ("H", "torque_limit"):
            object.__setattr__(self, name, validation.float_tuple(name, getattr(self, name)))
        for name in ("lam", "upsilon", "k", "mu0", "kappa"):
            validation.positive(name, getattr(self, name))
        validation.non_negative("gamma_hat_initial", self.gamma_hat_initial)
        validation.choice("sliding", self.sliding, SlidingReading)


class Mobayen(LastSignals, TrackingController):
    """signals(), shape (n,) unless noted: e (rad), edot (rad/s), r (rad/s), w (the
    sliding vector the law acts on, rad/s), upsilon_a (rad/s^2), gamma_hat (1,), tau (N m).
    The integral states are those used in this step."""

    def __init__(
        self,
        model: RobotModel,
        reference: Reference,
        options: MobayenOptions = MobayenOptions(),
        period_s: float = 1e-3,
    ):
        super().__init__(model, reference, options, period_s)
        n = self.n_joints
        self._H = np.array(validation.per_joint("H", options.H, n))
        self._clamp = TorqueClamp(options.torque_limit, n)
        self._t0 = 0.0
        self._r0 = np.zeros(n)
        self._upsilon_a = np.zeros(n)
        self._gamma_hat = options.gamma_hat_initial
        self._last: dict[str, np.ndarray] = {}

    def reset(self, t0: float, q0: np.ndarray, qdot0: np.ndarray) -> None:
        ref = self.reference(t0)
        self._t0 = t0
        self._r0 = (qdot0 - ref.qd) + self.options.lam * (q0 - ref.q)
        self._upsilon_a = np.zeros(self.n_joints)
        self._gamma_hat = self.options.gamma_hat_initial
        self._last = {}

    def step(self, t: float, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        o = self.options
        ref = self.reference(t)
        e, edot = q - ref.q, qdot - ref.qd
        r = edot + o.lam * e
        fading_r0 = self._r0 * math.exp(-o.upsilon * (t - self._t0))  # r(0) e^(-upsilon t)
        rho = r - fading_r0
        w = self._H * rho if o.sliding == "per_joint" else self._H * float(self._H @ rho)
        inertia = self.model.M(q)
        tau_eq = inertia @ (ref.qdd - o.lam * edot - o.upsilon * fading_r0) + self.model.h(q, qdot)
        upsilon_a, gamma_hat = self._upsilon_a, self._gamma_hat
        tau_au = -inertia @ (o.k * w + o.mu0 * sig(w, 0.5) + upsilon_a)
        tau = self._clamp(tau_eq + tau_au)

        self._upsilon_a = upsilon_a + self.period_s * gamma_hat * np.sign(w)
        self._gamma_hat = gamma_hat + self.period_s * o.kappa * float(np.linalg.norm(w))
        self._last = dict(e=e, edot=edot, r=r, w=w, upsilon_a=upsilon_a,
                          gamma_hat=np.array([gamma_hat]))
        return tau
