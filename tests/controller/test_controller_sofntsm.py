"""SOFNTSM: adaptation dead zone, limits, initial torque, and the step against a plain
transcription of the paper's equations."""

import math
from pathlib import Path

import numpy as np
import pytest

from arm_simulation import PaperReference
from controller.reference import ReferenceSample
from controller.sofntsm import Sofntsm, SofntsmOptions
from controller.two_link import TwoLinkArm
from plain_sofntsm import PlainSofntsm

DT = 1e-3
PAPER_URDF = Path(__file__).resolve().parents[2] / "controller" / "models" / "two_link_paper.urdf"


class StillReference:
    """Hold the arm at qd (rad)."""

    def __init__(self, qd):
        self.qd = np.array(qd, dtype=float)
        self.n_joints = len(self.qd)

    def __call__(self, t):
        zero = np.zeros(self.n_joints)
        return ReferenceSample(self.qd, zero, zero, zero)


class ProtocolOnly:
    """The same model seen only through the RobotModel protocol (no fast path)."""

    def __init__(self, model):
        self._model = model
        self.n_joints = model.n_joints
        for name in ("M", "C", "G", "h", "M_dot", "h_dot"):
            setattr(self, name, getattr(model, name))


def hold_offset(options, offset, steps, qd=(0.4, 1.1)):
    """Feed a constant position error `offset` (rad) at rest; return the controller."""
    controller = Sofntsm(TwoLinkArm.paper_nominal(), StillReference(qd), options, DT)
    q, qdot = np.array(qd) + offset, np.zeros(2)
    controller.reset(0.0, q, qdot)
    for k in range(steps):
        controller.step(k * DT, q, qdot)
    return controller, q


def expected_sigma_at_rest(options, offset):
    """At rest with constant error e: s = alpha e, s' = 0, sigma = K1 s + K2 sig^(q/p)(s)
    (|s| >= mu here), from eqs. (7), (8)."""
    s = np.array(options.alpha) * offset
    r = options.q / options.p
    assert np.all(np.abs(s) >= options.mu)
    return np.array(options.k1) * s + np.array(options.k2) * np.sign(s) * np.abs(s) ** r


def test_dead_zone_freezes_the_gains_below_epsilon():
    options = SofntsmOptions(v0_hat_initial=0.3, v1_hat_initial=0.2, v2_hat_initial=0.1, epsilon=0.5)
    offset = np.array([0.001, -0.0015])
    assert np.linalg.norm(expected_sigma_at_rest(options, offset)) < options.epsilon
    controller, _ = hold_offset(options, offset, 200)
    np.testing.assert_array_equal(controller.signals()["v_hat"], [0.3, 0.2, 0.1])


def test_gains_grow_by_eq_19_to_21_above_epsilon():
    options = SofntsmOptions()
    offset = np.array([0.02, -0.03])
    norm_sigma = np.linalg.norm(expected_sigma_at_rest(options, offset))
    assert norm_sigma > options.epsilon
    steps = 100
    controller, q = hold_offset(options, offset, steps + 1)  # v_hat as used in step steps+1
    v_hat = controller.signals()["v_hat"]
    growth = steps * DT * norm_sigma * np.array([1.0, np.linalg.norm(q), 0.0])  # q' = 0
    np.testing.assert_allclose(v_hat, growth, rtol=1e-9)


def test_adaptive_gains_stop_at_the_cap():
    controller, _ = hold_offset(SofntsmOptions(v_hat_max=0.01), np.array([0.02, -0.03]), 500)
    v_hat = controller.signals()["v_hat"]
    assert v_hat[0] == 0.01 and v_hat[1] == 0.01


def test_torque_limit_does_not_wind_up():
    limit = (2.0, 3.0)
    options = SofntsmOptions(torque_limit=limit)
    arm, reference = TwoLinkArm.paper_nominal(), StillReference((0.4, 1.1))
    controller = Sofntsm(arm, reference, options, DT)
    q_low, q_high = reference.qd - 0.2, reference.qd + 0.2
    controller.reset(0.0, q_low, np.zeros(2))
    for k in range(2000):  # far longer than needed to reach the limit
        tau = controller.step(k * DT, q_low, np.zeros(2))
    np.testing.assert_array_equal(np.abs(tau), limit)
    # The error reverses: an integrator clamped at the limit leaves it at once; one that
    # had wound up beyond it would stay pinned for many periods.
    controller.step(2000 * DT, q_high, np.zeros(2))
    tau = controller.step(2001 * DT, q_high, np.zeros(2))
    assert np.all(np.abs(tau) < np.array(limit))


def test_initial_torque_options():
    arm, reference = TwoLinkArm.paper_nominal(), PaperReference()
    q0, qdot0 = np.array([0.2, 2.1]), np.array([0.0, -0.1])
    zero = Sofntsm(arm, reference, SofntsmOptions(initial_torque="zero"))
    zero.reset(0.0, q0, qdot0)
    np.testing.assert_array_equal(zero.step(0.0, q0, qdot0), [0.0, 0.0])
    static = Sofntsm(arm, reference, SofntsmOptions(initial_torque="static_equivalent"))
    static.reset(0.0, q0, qdot0)
    expected = arm.M(q0) @ reference(0.0).qdd + arm.h(q0, qdot0)
    np.testing.assert_allclose(static.step(0.0, q0, qdot0), expected, rtol=1e-12)


def wandering_states(steps, seed=3):
    """A smooth made-up measured motion near the paper's workspace."""
    rng = np.random.default_rng(seed)
    freq, phase = rng.uniform(0.5, 3.0, 2), rng.uniform(0, 2 * math.pi, 2)
    for k in range(steps):
        t = k * DT
        yield t, np.array([0.8, 1.6]) + 0.5 * np.sin(freq * t + phase), 0.5 * freq * np.cos(freq * t + phase)


def torques(controller, steps=1500):
    states = list(wandering_states(steps))
    _, q0, qdot0 = states[0]
    controller.reset(0.0, q0, qdot0)
    return np.array([controller.step(t, q, qdot) for t, q, qdot in states])


OPTION_CASES = [
    pytest.param(SofntsmOptions(), id="table2"),
    pytest.param(SofntsmOptions(alpha=(5.0, 8.0), k1=(3.0, 4.0), beta=(50.0, 30.0),
                                initial_torque="static_equivalent", torque_limit=(40.0, 25.0),
                                v_hat_max=0.5, epsilon=0.05), id="diagonal_gains_limits"),
]


@pytest.mark.parametrize("options", OPTION_CASES)
def test_fast_path_matches_plain_transcription(options):
    arm, reference = TwoLinkArm.paper_nominal(), PaperReference()
    fast = torques(Sofntsm(arm, reference, options, DT))
    plain = torques(PlainSofntsm(arm, reference, options, DT))
    np.testing.assert_allclose(fast, plain, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("options", OPTION_CASES)
def test_generic_path_matches_fast_path(options):
    arm, reference = TwoLinkArm.paper_nominal(), PaperReference()
    fast = torques(Sofntsm(arm, reference, options, DT))
    generic = torques(Sofntsm(ProtocolOnly(arm), reference, options, DT))
    np.testing.assert_allclose(generic, fast, rtol=1e-10, atol=1e-10)


class WithFloatTerms(ProtocolOnly):
    """Any model offering controller.model.FloatTerms, terms taken from its array methods (and counted)."""

    def __init__(self, model):
        super().__init__(model)
        self.calls = 0

    def terms(self, q, qdot, qddot):
        self.calls += 1
        q, qdot, qddot = np.array(q), np.array(qdot), np.array(qddot)
        upper = np.triu_indices(self.n_joints)
        return (*self.M(q)[upper], *self.h(q, qdot), *self.M_dot(q, qdot)[upper], *self.h_dot(q, qdot, qddot))


class Swing:
    """q_i = 0.3 + 0.4 sin(w_i t) for any joint count."""

    def __init__(self, n_joints):
        self.n_joints, self.w = n_joints, np.linspace(1.0, 2.9, n_joints)

    def __call__(self, t):
        s, c, w = np.sin(self.w * t), np.cos(self.w * t), self.w
        return ReferenceSample(0.3 + 0.4 * s, 0.4 * w * c, -0.4 * w**2 * s, -0.4 * w**3 * c)


def swing_torques(controller, n, steps=300):
    rng = np.random.default_rng(6)
    freq = rng.uniform(0.5, 3.0, n)
    controller.reset(0.0, np.full(n, 0.3), np.zeros(n))
    return np.array([controller.step(k * DT, 0.3 + 0.4 * np.sin(freq * k * DT), 0.4 * freq * np.cos(freq * k * DT))
                     for k in range(steps)])


def test_any_model_offering_float_terms_takes_the_fast_path():
    arm, reference = TwoLinkArm.paper_nominal(), PaperReference()
    model = WithFloatTerms(arm)
    offered = torques(Sofntsm(model, reference, SofntsmOptions(), DT))
    assert model.calls > 0
    np.testing.assert_allclose(offered, torques(Sofntsm(ProtocolOnly(arm), reference, SofntsmOptions(), DT)),
                               rtol=1e-10, atol=1e-10)


def test_float_terms_of_six_joints_give_the_generic_law():
    pytest.importorskip("pinocchio", reason="pinocchio not importable: pip install sofntsm-hil[urdf]")
    from controller.urdf_model import UrdfModel

    urdf = UrdfModel(PAPER_URDF.with_name("six_joint_arm.urdf"))
    options = SofntsmOptions(k1=(3.0,) * 6, k2=(3.0,) * 6, alpha=(5.0,) * 6, beta=(50.0,) * 6)
    model = WithFloatTerms(urdf)
    offered = swing_torques(Sofntsm(model, Swing(6), options, DT), 6)
    assert model.calls > 0
    generic = swing_torques(Sofntsm(urdf, Swing(6), options, DT), 6)
    np.testing.assert_allclose(offered, generic, rtol=1e-9, atol=1e-9)


class WithDynamicsTerms(ProtocolOnly):
    """A model offering controller.model.DynamicsTerms through the URDF model's (calls counted)."""

    def __init__(self, model):
        super().__init__(model)
        self.calls = 0

    def dynamics_terms(self, q, qdot, qddot):
        self.calls += 1
        return self._model.dynamics_terms(q, qdot, qddot)

    def solve_inertia(self, rhs):
        return self._model.solve_inertia(rhs)


def test_dynamics_terms_of_six_joints_give_the_plain_law():
    """The generic path from the model's one call against the plain transcription (its four methods)
    and against the generic path on the four methods."""
    pytest.importorskip("pinocchio", reason="pinocchio not importable: pip install sofntsm-hil[urdf]")
    from controller.urdf_model import UrdfModel

    urdf = UrdfModel(PAPER_URDF.with_name("six_joint_arm.urdf"))
    options = SofntsmOptions(k1=(3.0,) * 6, k2=(3.0,) * 6, alpha=(5.0,) * 6, beta=(50.0,) * 6,
                             torque_limit=(60.0,) * 6)
    model = WithDynamicsTerms(urdf)
    offered = swing_torques(Sofntsm(model, Swing(6), options, DT), 6)
    assert model.calls > 0
    plain = swing_torques(PlainSofntsm(urdf, Swing(6), options, DT), 6)
    separate = swing_torques(Sofntsm(ProtocolOnly(urdf), Swing(6), options, DT), 6)
    np.testing.assert_allclose(offered, plain, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(offered, separate, rtol=1e-10, atol=1e-10)


def test_urdf_model_drives_the_same_law():
    pytest.importorskip("pinocchio", reason="pinocchio not importable: pip install sofntsm-hil[urdf]")
    from controller.urdf_model import UrdfModel

    reference = PaperReference()
    analytic = torques(Sofntsm(TwoLinkArm.paper_nominal(), reference))
    urdf = torques(Sofntsm(UrdfModel(PAPER_URDF), reference))
    np.testing.assert_allclose(urdf, analytic, rtol=1e-8, atol=1e-8)


def test_signals_are_the_last_step():
    arm = TwoLinkArm.paper_nominal()
    controller = Sofntsm(arm, PaperReference())
    q0, qdot0 = np.array([0.2, 2.1]), np.array([0.0, -0.1])
    controller.reset(0.0, q0, qdot0)
    tau0 = controller.step(0.0, q0, qdot0)
    tau1 = controller.step(DT, q0 + DT * qdot0, qdot0)
    signals = controller.signals()
    reference = PaperReference()(DT)
    np.testing.assert_allclose(signals["e"], q0 + DT * qdot0 - reference.q)
    assert "tau" not in signals  # tau1 is what step returned: the loop records it
    # the torque of step 1 is the integral (12) advanced from step 0 by its derivative
    np.testing.assert_allclose(tau1, tau0 + DT * signals_after_first_step(arm, q0, qdot0))
    for name in ("edot", "eddot", "s", "sigma", "lambda", "qddot_est", "tau_dot"):
        assert signals[name].shape == (2,)
    assert signals["v_hat"].shape == (3,)


def signals_after_first_step(arm, q0, qdot0):
    controller = Sofntsm(arm, PaperReference())
    controller.reset(0.0, q0, qdot0)
    controller.step(0.0, q0, qdot0)
    return controller.signals()["tau_dot"]


def test_the_flat_signal_row_is_signals_in_the_layout_order():
    """signal_row (what the run loop records) holds what signals() gives, name by name."""
    reference = PaperReference()
    controller = Sofntsm(TwoLinkArm.paper_nominal(), reference, SofntsmOptions(), DT)
    q, qdot = np.array([0.2, 2.1]), np.array([0.0, -0.1])
    controller.reset(0.0, q, qdot)
    for k in range(3):
        controller.step(k * DT, q + 1e-3 * k, qdot - 1e-2 * k)
    signals, layout = controller.signals(), controller.signal_layout()
    assert list(signals) == list(layout)
    assert all(signals[name].shape == shape for name, shape in layout.items())
    assert np.concatenate([signals[name] for name in layout]).tolist() == controller.signal_row()
    np.testing.assert_array_equal(signals["e"], q + 2e-3 - reference(2 * DT).q)
