"""Reference motions of the paper's Section 4 that need no controller run: what the paper's surfaces,
gains and initial state alone give, for docs/paper_fidelity.md (scripts/paper_fidelity.py).

- SOFNTSM with sigma = 0 from t = 0 (eq. 8): s' = -K1 s - K2 sig^(q/p)(s) from s(0) = e'(0) + alpha e(0),
  e' = -alpha e + s: the error of the ideal second-order sliding motion, no reaching phase.
- SOFNTSM's linear surface with s = 0 from t = 0 (eq. 7): e = e(0) e^(-alpha t), IAE = |e(0)| / alpha;
  the stated initial state excludes it (s(0) != 0).
- Mobayen's global surface with s = 0 from t = 0 (eq. 26, s(0) = 0 by design): per joint
  e' + lam e = r(0) e^(-upsilon t).
- ISV of following a motion exactly on the true plant of the scenario (Table 1 masses, eq. 24
  disturbance, with or without the payload step): tau = M(q) q'' + C(q, q') q' + G(q) - tau_d.

Everything is read from the scenario (initial state, reference, plant) and the controllers' default
options (Tables 2 and 3); nothing here is fitted."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from controller.mobayen import MobayenOptions
from controller.sofntsm import SofntsmOptions
from controller.two_link import TwoLinkArm
from core.scenario import PLANT_JOINTS, Scenario

GRID_S = 1e-4  # s: 100 samples per period of eq. (24)'s 100 Hz term


@dataclass(frozen=True)
class Motion:
    """An error motion e(t) (rad) per joint on the grid t (s), with its derivatives."""

    t: np.ndarray  # (N,)
    e: np.ndarray  # (N, n)
    edot: np.ndarray
    eddot: np.ndarray

    def iae(self) -> np.ndarray:
        return np.trapezoid(np.abs(self.e), self.t, axis=0)

    def itae(self) -> np.ndarray:
        return np.trapezoid(self.t[:, None] * np.abs(self.e), self.t, axis=0)


def initial_error(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(e(0), e'(0)) of the scenario's initial state against its reference."""
    p = scenario.plant_parameters
    q0 = np.array([p[f"q{j}_start"] for j in range(1, PLANT_JOINTS + 1)])
    qdot0 = np.array([p[f"qdot{j}_start"] for j in range(1, PLANT_JOINTS + 1)])
    ref = scenario.reference(0.0)
    return q0 - ref.q, qdot0 - ref.qd


def _grid(duration_s: float) -> np.ndarray:
    return np.linspace(0.0, duration_s, round(duration_s / GRID_S) + 1)


def sofntsm_sliding_motion(scenario: Scenario, options: SofntsmOptions = SofntsmOptions()) -> Motion:
    """sigma = 0 from t = 0 with the first case of (9): sigma_bar = sigma = 0 keeps lambda = sig^(q/p).
    s has a closed form (y = |s|^(1-r) obeys y' = -(1-r)(k1 y + k2)); e is integrated at tight
    tolerances."""
    r = options.q / options.p
    e0, edot0 = initial_error(scenario)
    t = _grid(scenario.duration_s)
    e, edot, eddot = (np.empty((t.size, PLANT_JOINTS)) for _ in range(3))
    for j in range(PLANT_JOINTS):
        alpha, k1, k2 = options.alpha[j], options.k1[j], options.k2[j]
        s0 = edot0[j] + alpha * e0[j]
        y0 = abs(s0) ** (1.0 - r)

        def s_of(time, s0=s0, y0=y0, k1=k1, k2=k2):
            y = np.maximum((y0 + k2 / k1) * np.exp(-(1.0 - r) * k1 * time) - k2 / k1, 0.0)
            return math.copysign(1.0, s0) * y ** (1.0 / (1.0 - r))

        solution = solve_ivp(lambda time, x, alpha=alpha, s_of=s_of: [-alpha * x[0] + s_of(time)],
                             (0.0, t[-1]), [e0[j]], rtol=1e-11, atol=1e-13, dense_output=True, max_step=1e-3)
        s = s_of(t)
        sdot = -k1 * s - k2 * np.sign(s) * np.abs(s) ** r
        e[:, j] = solution.sol(t)[0]
        edot[:, j] = -alpha * e[:, j] + s
        eddot[:, j] = -alpha * edot[:, j] + sdot
    return Motion(t, e, edot, eddot)


def sofntsm_linear_surface_motion(scenario: Scenario, options: SofntsmOptions = SofntsmOptions()) -> Motion:
    """s = 0 from t = 0: e = e(0) e^(-alpha t)."""
    e0, _ = initial_error(scenario)
    t = _grid(scenario.duration_s)
    alpha = np.array(options.alpha[:PLANT_JOINTS])
    e = e0 * np.exp(-np.outer(t, alpha))
    return Motion(t, e, -alpha * e, alpha**2 * e)


def mobayen_surface_motion(scenario: Scenario, options: MobayenOptions = MobayenOptions()) -> Motion:
    """On Mobayen's global surface from t = 0, every joint (the per-joint reading holds each there):
    e' + lam e = r(0) e^(-upsilon t), r(0) = e'(0) + lam e(0)."""
    e0, edot0 = initial_error(scenario)
    lam, upsilon = options.lam, options.upsilon
    r0 = edot0 + lam * e0
    t = _grid(scenario.duration_s)[:, None]
    forced = r0 / (lam - upsilon)
    e = (e0 - forced) * np.exp(-lam * t) + forced * np.exp(-upsilon * t)
    edot = -lam * (e0 - forced) * np.exp(-lam * t) - upsilon * forced * np.exp(-upsilon * t)
    eddot = lam**2 * (e0 - forced) * np.exp(-lam * t) + upsilon**2 * forced * np.exp(-upsilon * t)
    return Motion(t[:, 0], e, edot, eddot)


def exact_tracking_motion(scenario: Scenario) -> Motion:
    """e = 0 throughout (what no controller can do from the stated initial state)."""
    t = _grid(scenario.duration_s)
    zero = np.zeros((t.size, PLANT_JOINTS))
    return Motion(t, zero, zero, zero)


def _disturbance(scenario: Scenario, t: np.ndarray) -> np.ndarray:
    """tau_d (N m) of the scenario's [[plant.disturbance]] at the times t, shape (N, n)."""
    p = scenario.plant_parameters
    out = np.zeros((t.size, PLANT_JOINTS))
    for j in range(1, PLANT_JOINTS + 1):
        out[:, j - 1] = p.get(f"d{j}_offset", 0.0)
        k = 1
        while f"d{j}_amp{k}" in p:
            out[:, j - 1] += p[f"d{j}_amp{k}"] * np.sin(p[f"d{j}_omega{k}"] * t + p[f"d{j}_phase{k}"])
            k += 1
    return out


def isv_on_true_plant(scenario: Scenario, motion: Motion, payload_step: bool) -> np.ndarray:
    """ISV (N^2 m^2 s) per joint of the torque that makes the scenario's true arm follow qd + e exactly."""
    return np.trapezoid(tracking_torques(scenario, motion, payload_step) ** 2, motion.t, axis=0)


def tracking_torques(scenario: Scenario, motion: Motion, payload_step: bool) -> np.ndarray:
    """The torque (N m, (N, n)) that makes the scenario's true arm follow qd + e exactly, on motion.t."""
    p = scenario.plant_parameters
    arms = {m2: TwoLinkArm(p["m1"], m2, p["l1"], p["l2"], p["J1"], p["J2"], p["g"])
            for m2 in (p["m2"], p.get("m2_load", p["m2"]))}
    ref = scenario.reference.sample_many(motion.t)
    q, qdot, qddot = ref.q + motion.e, ref.qd + motion.edot, ref.qdd + motion.eddot
    loaded = payload_step and p["load_change"]
    m2 = np.where(loaded & (motion.t >= p.get("t_load", np.inf)), p.get("m2_load", p["m2"]), p["m2"])
    tau = np.empty_like(q)
    for value in np.unique(m2):
        arm, k = arms[value], m2 == value
        # eq. (22) term by term on whole arrays: TwoLinkArm's term helpers are plain arithmetic (its
        # public M(), h() take one state at a time, 50 000 calls per motion here)
        m11, m12, m22 = arm._inertia(np.cos(q[k, 1]))
        c1, c2 = arm._coriolis_times_qdot(np.sin(q[k, 1]), qdot[k, 0], qdot[k, 1])
        g1, g2 = arm._gravity(np.cos(q[k, 0]), np.cos(q[k, 0] + q[k, 1]))
        tau[k, 0] = m11 * qddot[k, 0] + m12 * qddot[k, 1] + c1 + g1
        tau[k, 1] = m12 * qddot[k, 0] + m22 * qddot[k, 1] + c2 + g2
    return tau - _disturbance(scenario, motion.t)
