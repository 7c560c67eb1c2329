"""Adaptive second-order fast nonsingular terminal sliding mode control (SOFNTSM),
Yi & Zhai, ISA Transactions 90 (2019) 41-51, eqs. (7)-(13) with the dead-zone
adaptation (19)-(21), for n joints.

Discrete reading, once per period dt at t_k:
- the torque is the integral (12) of u_eq' + u_au'; step() returns the integral up to
  t_k and then advances it by forward Euler with the derivative sampled at t_k,
  tau_{k+1} = tau_k + dt (u_eq' + u_au')(t_k), clamped to the torque limit (anti-windup:
  the integrator state never leaves the limits);
- the adaptive gains v_hat advance by forward Euler of (19)-(21) alike;
- e'' (and q'' in dh/dt) come from an acceleration estimate from measured velocities.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from math import copysign
from typing import Literal

import numpy as np

from controller import validation
from controller.acceleration import EstimatorName, make_acceleration_estimator
from controller.model import FloatTerms, RobotModel
from controller.reference import Reference
from controller.terminal_sliding import TerminalLambda
from controller.tracking import TrackingController

InitialTorque = Literal["zero", "static_equivalent"]


@dataclass(frozen=True)
class SofntsmOptions:
    """Gains and choices; defaults are Table 2 of the paper (n = 2).

    p, q: odd integers, exponent q/p of sig^(q/p) in (8), 1/2 < q/p < 1.
    mu: half-width of the band of (9) where lambda is quadratic, in the units of s (rad/s).
    k1, k2, alpha, beta: per-joint diagonals of K1 (1/s), K2 ((rad/s)^(1 - q/p) / s),
        alpha (1/s), beta (1/s).
    v0_hat_initial, v1_hat_initial, v2_hat_initial: v_hat_i(0) of (14).
    epsilon: dead zone of (19)-(21) on ||sigma|| (rad/s^2); 0 gives the plain law (14).
    initial_torque: tau(t0) of (12), which the paper leaves open.
        "zero": eq. (12) read literally.
        "static_equivalent": M0(q0) qd''(t0) + h0(q0, q0'), the torque with which the
        nominal model would start with e''(t0) = 0.
    torque_limit: per joint (N m); () for none. The integrated torque is clamped to it.
    v_hat_max: cap on each adaptive gain v_hat_i; inf for none.
    acceleration_estimator: how q'' is estimated from measured q' (controller.acceleration);
        the plain backward difference is the default: on the paper's scenario it tracks
        best (tests/controller/test_controller_estimators.py prints the comparison).
    acceleration_filter_time_constant_s: low-pass time constant (s) of
        "backward_difference"; 0 for the plain difference.
    levant_lipschitz: L (rad/s^3) of "levant", a bound on |q'''| that must hold through
        the closed-loop transient too (see LevantDifferentiator).
    """

    p: int = 5
    q: int = 3
    mu: float = 0.005
    k1: tuple[float, ...] = (3.0, 3.0)
    k2: tuple[float, ...] = (3.0, 3.0)
    alpha: tuple[float, ...] = (5.0, 5.0)
    beta: tuple[float, ...] = (50.0, 50.0)
    v0_hat_initial: float = 0.0
    v1_hat_initial: float = 0.0
    v2_hat_initial: float = 0.0
    epsilon: float = 0.2
    initial_torque: InitialTorque = "zero"
    torque_limit: tuple[float, ...] = ()
    v_hat_max: float = math.inf
    acceleration_estimator: EstimatorName = "backward_difference"
    acceleration_filter_time_constant_s: float = 0.0
    levant_lipschitz: float = 500.0

    def __post_init__(self) -> None:
        validation.odd_fraction("p", self.p, "q", self.q)
        validation.positive("mu", self.mu)
        for name in ("k1", "k2", "alpha", "beta", "torque_limit"):
            object.__setattr__(self, name, validation.float_tuple(name, getattr(self, name)))
        for name in ("v0_hat_initial", "v1_hat_initial", "v2_hat_initial", "epsilon",
                     "acceleration_filter_time_constant_s"):
            validation.non_negative(name, getattr(self, name))
        validation.positive("v_hat_max", self.v_hat_max, allow_inf=True)
        if self.v_hat_max < max(self.v0_hat_initial, self.v1_hat_initial, self.v2_hat_initial):
            raise ValueError("v_hat_max must not be below v0/v1/v2_hat_initial")
        validation.positive("levant_lipschitz", self.levant_lipschitz)
        validation.choice("initial_torque", self.initial_torque, InitialTorque)
        validation.choice("acceleration_estimator", self.acceleration_estimator, EstimatorName)


class Sofntsm(TrackingController):
    """SOFNTSM joint-torque controller (Controller protocol).

    signals() of the last step, each shape (n,) unless noted:
      e (rad), edot (rad/s), eddot (rad/s^2, from the estimate): tracking error q - qd;
      s (rad/s) of (7); sigma (rad/s^2) of (8); lambda: lambda(s) of (9);
      qddot_est (rad/s^2): the acceleration estimate;
      v_hat, shape (3,): v_hat_0 (rad/s^3), v_hat_1 (1/s^3), v_hat_2 (1/(rad s)) of (19)-(21)
        as used in this step;
      tau (N m): the torque returned; tau_dot (N m/s): u_eq' + u_au' of (13).
    """

    def __init__(
        self,
        model: RobotModel,
        reference: Reference,
        options: SofntsmOptions = SofntsmOptions(),
        period_s: float = 1e-3,
    ):
        super().__init__(model, reference, options, period_s)
        n = self.n_joints
        self._joint_gains = list(zip(  # (alpha_i, k1_i, k2_i, beta_i) per joint
            validation.per_joint("alpha", options.alpha, n),
            validation.per_joint("k1", options.k1, n),
            validation.per_joint("k2", options.k2, n),
            validation.per_joint("beta", options.beta, n),
        ))
        self._epsilon = options.epsilon
        self._v_hat_max = options.v_hat_max
        self._tau_max = validation.torque_limits(options.torque_limit, n)
        self._lambda = TerminalLambda(options.q / options.p, options.mu)
        self._estimator = make_acceleration_estimator(
            options.acceleration_estimator, period_s,
            filter_time_constant_s=options.acceleration_filter_time_constant_s,
            levant_lipschitz=options.levant_lipschitz,
        )
        # Fast paths on plain floats: a model that gives all its terms at once (controller.model.FloatTerms),
        # a reference that gives its samples (controller.reference.FloatSamples), an estimator on floats.
        self._float_terms = getattr(model, "terms", None)
        # Else the generic path on arrays, from one call if the model offers it (controller.model.DynamicsTerms).
        terms_model = model if hasattr(model, "dynamics_terms") else _SeparateTerms(model)
        self._dynamics_terms, self._solve_inertia = terms_model.dynamics_terms, terms_model.solve_inertia
        self._reference_floats = getattr(reference, "sample_floats", None) or self._reference_as_floats
        self._estimate = getattr(self._estimator, "update_floats", None) or self._estimate_as_floats
        self._tau: list[float] = [0.0] * n
        self._v_hat: list[float] = [0.0, 0.0, 0.0]
        self._last: tuple | None = None  # what signals() reports, kept raw
        if n == 2:
            self.step = self._two_joint_step  # the same law without the loops (see there)

    def reset(self, t0: float, q0: np.ndarray, qdot0: np.ndarray) -> None:
        options = self.options
        self._estimator.reset(qdot0)
        self._v_hat = [options.v0_hat_initial, options.v1_hat_initial, options.v2_hat_initial]
        if options.initial_torque == "zero":
            tau0 = [0.0] * self.n_joints
        else:
            tau0 = (self.model.M(q0) @ self.reference(t0).qdd + self.model.h(q0, qdot0)).tolist()
        self._tau = self._clamped(tau0)
        self._last = None

    def step(self, t: float, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        qd, qd_dot, qd_ddot, qd_dddot = self._reference_floats(t)
        q_l, qdot_l = q.tolist(), qdot.tolist()
        qddot_l = self._estimate(qdot_l)
        norm_q, norm_qdot = math.hypot(*q_l), math.hypot(*qdot_l)
        v0, v1, v2 = self._v_hat
        rho = v0 + v1 * norm_q + v2 * norm_qdot * norm_qdot  # v0 + v1 ||q|| + v2 ||q'||^2, (13)

        per_joint = []
        evaluate = self._lambda.evaluate
        for qi, qdi, qddi, rq, rqd, rqdd, rqddd, (alpha, k1, k2, beta) in zip(
            q_l, qdot_l, qddot_l, qd, qd_dot, qd_ddot, qd_dddot, self._joint_gains,
        ):
            ei, edi, eddi = qi - rq, qdi - rqd, qddi - rqdd
            si = edi + alpha * ei  # (7)
            sdi = eddi + alpha * edi  # s' = e'' + alpha e'
            _, lam_i, lam_bar_i = evaluate(si, sdi, k1, k2)  # (9), (11)
            sigma_i = sdi + k1 * si + k2 * lam_i  # (8)
            # Everything M0 multiplies in (13), u_eq' and u_au' together:
            #   qd''' - alpha e'' - (K1 s' + K2 lambda_bar) - beta sigma - rho sign(sigma).
            # The paper prints "- alpha M0 e''"; differentiating (8) along (5) gives
            # M0 alpha e'' (as the proof's step (16) -> (17) needs); the two agree for
            # alpha = a I (Table 2).
            w_i = (
                rqddd - alpha * eddi - (k1 * sdi + k2 * lam_bar_i) - beta * sigma_i
                - rho * ((sigma_i > 0.0) - (sigma_i < 0.0))  # sign(sigma_i)
            )
            per_joint.append((ei, edi, eddi, si, sigma_i, lam_i, w_i))
        e, edot, eddot, s, sigma, lam, w = zip(*per_joint)  # each a tuple, one per joint

        # The model part of (13): d/dt(C0 q' + G0) - M0 (d/dt M0^-1)(tau - h0) + M0 w,
        # with -M0 (d/dt M0^-1) = M0' M0^-1.
        tau = self._tau
        if self._float_terms is not None:
            tau_dot = _torque_rate_from_terms(self._float_terms(q_l, qdot_l, qddot_l), tau, w)
        else:
            tau_dot = _torque_rate(self._dynamics_terms(q, qdot, np.array(qddot_l)), self._solve_inertia, tau, w)

        v_hat_used = self._v_hat
        norm_sigma = math.hypot(*sigma)
        if norm_sigma >= self._epsilon:  # dead zone, (19)-(21)
            self._adapt(norm_sigma, norm_q, norm_qdot)
        dt = self.period_s
        tau_next = [x + dt * y for x, y in zip(tau, tau_dot)]  # (12)
        self._tau = tau_next if self._tau_max is None else self._clamped(tau_next)
        self._last = (e, edot, eddot, s, sigma, lam, qddot_l, v_hat_used, tau_dot)
        return np.array(tau)

    def _two_joint_step(self, t: float, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """step() for two joints (self.step then): the same law, term for term and in the same order,
        with step()'s loop over the joints written out and the closed-form M0^-1 of
        _torque_rate_from_terms inline, because at two joints the loops and calls cost more than the
        arithmetic (benchmarks/bench_controller.py, benchmarks/HISTORY.md 2026-12-16)."""
        (qd_1, qd_2), (qd_dot_1, qd_dot_2), (qd_ddot_1, qd_ddot_2), qd_dddot = self._reference_floats(t)
        q_l, qdot_l = q.tolist(), qdot.tolist()
        qddot_l = self._estimate(qdot_l)
        (q_1, q_2), (qdot_1, qdot_2), (qddot_1, qddot_2) = q_l, qdot_l, qddot_l
        norm_q, norm_qdot = math.hypot(q_1, q_2), math.hypot(qdot_1, qdot_2)
        v0, v1, v2 = self._v_hat
        rho = v0 + v1 * norm_q + v2 * norm_qdot * norm_qdot  # v0 + v1 ||q|| + v2 ||q'||^2, (13)

        (alpha_1, k1_1, k2_1, beta_1), (alpha_2, k1_2, k2_2, beta_2) = self._joint_gains
        e_1, e_2 = q_1 - qd_1, q_2 - qd_2
        edot_1, edot_2 = qdot_1 - qd_dot_1, qdot_2 - qd_dot_2
        eddot_1, eddot_2 = qddot_1 - qd_ddot_1, qddot_2 - qd_ddot_2
        s_1, s_2 = edot_1 + alpha_1 * e_1, edot_2 + alpha_2 * e_2  # (7)
        sdot_1, sdot_2 = eddot_1 + alpha_1 * edot_1, eddot_2 + alpha_2 * edot_2  # s' = e'' + alpha e'
        # (9), (11) as TerminalLambda.evaluate gives them, per joint
        ratio, ratio_less_one, mu, gamma1, gamma2 = self._lambda.constants
        abs_s = abs(s_1)
        sig_s = copysign(abs_s**ratio, s_1)
        if abs_s < mu and sdot_1 + k1_1 * s_1 + k2_1 * sig_s != 0.0:  # |s| < mu, sigma_bar != 0
            lam_1 = gamma1 * s_1 + gamma2 * copysign(s_1 * s_1, s_1)  # (9), 2nd case
            lam_bar_1 = (gamma1 + 2.0 * gamma2 * abs_s) * sdot_1  # (11), 2nd case
        else:
            lam_1 = sig_s  # (9), 1st case
            lam_bar_1 = ratio * abs_s**ratio_less_one * sdot_1 if s_1 != 0.0 else 0.0  # (11), 1st case
        abs_s = abs(s_2)
        sig_s = copysign(abs_s**ratio, s_2)
        if abs_s < mu and sdot_2 + k1_2 * s_2 + k2_2 * sig_s != 0.0:
            lam_2 = gamma1 * s_2 + gamma2 * copysign(s_2 * s_2, s_2)  # (9), 2nd case
            lam_bar_2 = (gamma1 + 2.0 * gamma2 * abs_s) * sdot_2  # (11), 2nd case
        else:
            lam_2 = sig_s  # (9), 1st case
            lam_bar_2 = ratio * abs_s**ratio_less_one * sdot_2 if s_2 != 0.0 else 0.0  # (11), 1st case
        sigma_1, sigma_2 = sdot_1 + k1_1 * s_1 + k2_1 * lam_1, sdot_2 + k1_2 * s_2 + k2_2 * lam_2  # (8)
        # Everything M0 multiplies in (13), as in step()
        w_1 = (
            qd_dddot[0] - alpha_1 * eddot_1 - (k1_1 * sdot_1 + k2_1 * lam_bar_1) - beta_1 * sigma_1
            - rho * ((sigma_1 > 0.0) - (sigma_1 < 0.0))
        )
        w_2 = (
            qd_dddot[1] - alpha_2 * eddot_2 - (k1_2 * sdot_2 + k2_2 * lam_bar_2) - beta_2 * sigma_2
            - rho * ((sigma_2 > 0.0) - (sigma_2 < 0.0))
        )

        # The model part of (13): h0' + M0' M0^-1 (tau - h0) + M0 w
        tau = self._tau
        tau_1, tau_2 = tau
        if self._float_terms is not None:
            m11, m12, m22, h1, h2, md11, md12, md22, hd1, hd2 = self._float_terms(q_l, qdot_l, qddot_l)
            r1, r2 = tau_1 - h1, tau_2 - h2
            det = m11 * m22 - m12 * m12
            a1, a2 = (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det  # M0^-1 (tau - h0)
            tau_dot_1 = hd1 + md11 * a1 + md12 * a2 + m11 * w_1 + m12 * w_2
            tau_dot_2 = hd2 + md12 * a1 + md22 * a2 + m12 * w_1 + m22 * w_2
        else:
            terms = self._dynamics_terms(q, qdot, np.array(qddot_l))
            tau_dot_1, tau_dot_2 = _torque_rate(terms, self._solve_inertia, tau, (w_1, w_2))

        v_hat_used = self._v_hat
        norm_sigma = math.hypot(sigma_1, sigma_2)
        if norm_sigma >= self._epsilon:  # dead zone, (19)-(21)
            self._adapt(norm_sigma, norm_q, norm_qdot)
        dt = self.period_s
        tau_next = [tau_1 + dt * tau_dot_1, tau_2 + dt * tau_dot_2]  # (12)
        self._tau = tau_next if self._tau_max is None else self._clamped(tau_next)
        self._last = ((e_1, e_2), (edot_1, edot_2), (eddot_1, eddot_2), (s_1, s_2), (sigma_1, sigma_2),
                      (lam_1, lam_2), qddot_l, v_hat_used, (tau_dot_1, tau_dot_2))
        return np.array(tau)

    def _adapt(self, norm_sigma: float, norm_q: float, norm_qdot: float) -> None:
        """One forward-Euler step of (19)-(21) outside the dead zone, capped at v_hat_max."""
        v0, v1, v2 = self._v_hat
        dt = self.period_s
        v_hat = [v0 + dt * norm_sigma, v1 + dt * norm_sigma * norm_q, v2 + dt * norm_sigma * norm_qdot * norm_qdot]
        cap = self._v_hat_max
        self._v_hat = v_hat if cap == math.inf else [min(v, cap) for v in v_hat]

    def signal_layout(self) -> dict[str, tuple[int, ...]]:
        """signals()' names and shapes, in signal_row()'s order."""
        n = (self.n_joints,)
        return {"e": n, "edot": n, "eddot": n, "s": n, "sigma": n, "lambda": n, "qddot_est": n, "v_hat": (3,),
                "tau_dot": n}

    def signal_row(self) -> list[float]:
        """signals() of the last step as one flat list of floats (the run loop's trace row)."""
        e, edot, eddot, s, sigma, lam, qddot_est, v_hat, tau_dot = self._last
        return [*e, *edot, *eddot, *s, *sigma, *lam, *qddot_est, *v_hat, *tau_dot]

    def signals(self) -> dict[str, np.ndarray]:
        if self._last is None:
            return {}
        row, values, first = self.signal_row(), {}, 0
        for name, (width,) in self.signal_layout().items():  # tau is what step returns: the loop records it
            values[name] = np.array(row[first:first + width])
            first += width
        return values

    def _reference_as_floats(self, t: float) -> tuple[list[float], ...]:
        qd, qd_dot, qd_ddot, qd_dddot = self.reference(t)
        return qd.tolist(), qd_dot.tolist(), qd_ddot.tolist(), qd_dddot.tolist()

    def _estimate_as_floats(self, qdot: list[float]) -> list[float]:
        return self._estimator.update(np.array(qdot)).tolist()

    def _clamped(self, tau: list[float]) -> list[float]:
        if self._tau_max is None:
            return tau
        return [min(max(x, -limit), limit) for x, limit in zip(tau, self._tau_max)]


class _SeparateTerms:
    """controller.model.DynamicsTerms of a RobotModel without it: its four methods, a dense solve."""

    def __init__(self, model: RobotModel):
        self._model = model
        self._inertia = np.eye(model.n_joints)

    def dynamics_terms(
        self, q: np.ndarray, qdot: np.ndarray, qddot: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        model = self._model
        self._inertia = model.M(q)
        return self._inertia, model.h(q, qdot), model.M_dot(q, qdot), model.h_dot(q, qdot, qddot)

    def solve_inertia(self, rhs: np.ndarray) -> np.ndarray:
        return np.linalg.solve(self._inertia, rhs)


def _torque_rate(
    terms: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], solve_inertia, tau: list[float],
    w: tuple[float, ...],
) -> list[float]:
    """h0' + M0' M0^-1 (tau - h0) + M0 w from DynamicsTerms' (M0, h0, M0', h0') and its solve."""
    inertia, h, inertia_rate, h_rate = terms
    qddot_nominal = solve_inertia(np.subtract(tau, h))
    return (h_rate + inertia_rate.dot(qddot_nominal) + inertia.dot(w)).tolist()  # .dot: less overhead than @


def _torque_rate_from_terms(terms: tuple[float, ...], tau: list[float], w: tuple[float, ...]) -> list[float]:
    """_torque_rate from FloatTerms.terms on floats, M0^-1 (tau - h0) by Cholesky (two joints: in
    Sofntsm._two_joint_step, in closed form)."""
    n = len(tau)
    packed = n * (n + 1) // 2
    inertia = _unpacked(terms[:packed], n)
    h = terms[packed:packed + n]
    inertia_rate = _unpacked(terms[packed + n:2 * packed + n], n)
    h_rate = terms[2 * packed + n:]
    a = _cholesky_solve(inertia, [x - y for x, y in zip(tau, h)])
    return [hd + _dot(md, a) + _dot(m, w) for hd, md, m in zip(h_rate, inertia_rate, inertia)]


def _unpacked(upper: tuple[float, ...], n: int) -> list[list[float]]:
    """The symmetric (n, n) matrix of its upper triangle given row by row."""
    rows = [[0.0] * n for _ in range(n)]
    k = 0
    for i in range(n):
        for j in range(i, n):
            rows[i][j] = rows[j][i] = upper[k]
            k += 1
    return rows


def _dot(x: list[float], y: list[float]) -> float:
    return sum(a * b for a, b in zip(x, y))


def _cholesky_solve(matrix: list[list[float]], rhs: list[float]) -> list[float]:
    """x with matrix x = rhs, matrix symmetric positive definite (an inertia matrix)."""
    n = len(rhs)
    lower = [[0.0] * n for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            residual = matrix[i][j] - sum(lower[i][k] * lower[j][k] for k in range(j))
            lower[i][j] = math.sqrt(residual) if i == j else residual / lower[j][j]
    y = [0.0] * n
    for i in range(n):
        y[i] = (rhs[i] - sum(lower[i][k] * y[k] for k in range(i))) / lower[i][i]
    x = [0.0] * n
    for i in reversed(range(n)):
        x[i] = (y[i] - sum(lower[k][i] * x[k] for k in range(i + 1, n))) / lower[i][i]
    return x
