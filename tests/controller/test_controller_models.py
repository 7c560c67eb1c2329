"""The robot models: eq. (22) analytic vs the URDF through Pinocchio, and the calculus."""

import dataclasses
import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from controller.two_link import TwoLinkArm

MODELS_DIR = Path(__file__).resolve().parents[2] / "controller" / "models"
PAPER_URDF = MODELS_DIR / "two_link_paper.urdf"
SIX_JOINT_URDF = MODELS_DIR / "six_joint_arm.urdf"

needs_pinocchio = pytest.mark.skipif(
    importlib.util.find_spec("pinocchio") is None, reason="pinocchio not importable: pip install sofntsm-hil[urdf]"
)


def urdf_model(path):
    from controller.urdf_model import UrdfModel

    return UrdfModel(path)


def random_states(n, count, seed=1):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield rng.uniform(-math.pi, math.pi, n), rng.uniform(-3, 3, n), rng.uniform(-10, 10, n)


MODEL_FACTORIES = [
    pytest.param(TwoLinkArm.paper_nominal, id="two_link_analytic"),
    pytest.param(lambda: urdf_model(PAPER_URDF), id="two_link_urdf", marks=needs_pinocchio),
    pytest.param(lambda: urdf_model(SIX_JOINT_URDF), id="six_joint_urdf", marks=needs_pinocchio),
]


@needs_pinocchio
def test_paper_urdf_gives_eq_22():
    analytic, urdf = TwoLinkArm.paper_nominal(), urdf_model(PAPER_URDF)
    assert urdf.n_joints == 2
    for q, qdot, qddot in random_states(2, 200):
        np.testing.assert_allclose(urdf.M(q), analytic.M(q), rtol=0, atol=1e-10)
        np.testing.assert_allclose(urdf.C(q, qdot) @ qdot, analytic.C(q, qdot) @ qdot, atol=1e-10)
        np.testing.assert_allclose(urdf.G(q), analytic.G(q), atol=1e-10)
        np.testing.assert_allclose(urdf.h(q, qdot), analytic.h(q, qdot), atol=1e-10)
        np.testing.assert_allclose(urdf.M_dot(q, qdot), analytic.M_dot(q, qdot), atol=1e-10)
        np.testing.assert_allclose(
            urdf.h_dot(q, qdot, qddot), analytic.h_dot(q, qdot, qddot), atol=1e-10
        )


def test_gravity_of_point_masses_by_hand():
    """q = 0 is horizontal: each mass pulls with m g times its horizontal lever arm."""
    arm = TwoLinkArm(m1=0.7, m2=1.3, l1=0.9, l2=0.6, J1=2.0, J2=3.0, g=9.81)
    g = 9.81
    horizontal = arm.G(np.array([0.0, 0.0]))
    assert horizontal == pytest.approx([(0.7 * 0.9 + 1.3 * 1.5) * g, 1.3 * 0.6 * g])
    upright = arm.G(np.array([math.pi / 2, 0.0]))  # straight up: no lever arm
    assert upright == pytest.approx([0.0, 0.0], abs=1e-12)
    elbow_up = arm.G(np.array([0.0, math.pi / 2]))  # link 2 vertical: only m2 at l1 pulls j1
    assert elbow_up == pytest.approx([(0.7 + 1.3) * 0.9 * g, 0.0], abs=1e-12)


@pytest.mark.parametrize("make_model", MODEL_FACTORIES)
def test_M_symmetric_positive_definite(make_model):
    model = make_model()
    for q, _, _ in random_states(model.n_joints, 50):
        inertia = model.M(q)
        np.testing.assert_array_equal(inertia, inertia.T)
        assert np.linalg.eigvalsh(inertia).min() > 0.0


@pytest.mark.parametrize("make_model", MODEL_FACTORIES)
def test_rates_match_central_differences(make_model):
    """M_dot and h_dot against central differences along q(t) = q + q' t + q'' t^2 / 2."""
    model, step = make_model(), 1e-6
    for q, qdot, qddot in random_states(model.n_joints, 20):
        def path(t):
            return q + qdot * t + 0.5 * qddot * t * t, qdot + qddot * t
        (q_plus, v_plus), (q_minus, v_minus) = path(step), path(-step)
        m_rate = (model.M(q_plus) - model.M(q_minus)) / (2 * step)
        h_rate = (model.h(q_plus, v_plus) - model.h(q_minus, v_minus)) / (2 * step)
        np.testing.assert_allclose(model.M_dot(q, qdot), m_rate, atol=1e-6)
        np.testing.assert_allclose(model.h_dot(q, qdot, qddot), h_rate, atol=1e-5)


@pytest.mark.parametrize("make_model", MODEL_FACTORIES)
def test_M_dot_is_C_plus_C_transpose(make_model):
    model = make_model()
    for q, qdot, _ in random_states(model.n_joints, 50):
        coriolis = model.C(q, qdot)
        np.testing.assert_allclose(model.M_dot(q, qdot), coriolis + coriolis.T, atol=1e-10)


@pytest.mark.parametrize("make_model", MODEL_FACTORIES)
def test_h_is_C_qdot_plus_G(make_model):
    model = make_model()
    for q, qdot, _ in random_states(model.n_joints, 20):
        np.testing.assert_allclose(model.h(q, qdot), model.C(q, qdot) @ qdot + model.G(q),
                                   atol=1e-10)


def test_fast_terms_match_array_methods():
    arm = dataclasses.replace(TwoLinkArm.paper_nominal(), m1=0.5, m2=1.5)
    for q, qdot, qddot in random_states(2, 20):
        terms = arm.terms(q.tolist(), qdot.tolist(), qddot.tolist())
        inertia, m_rate = arm.M(q), arm.M_dot(q, qdot)
        expected = (inertia[0, 0], inertia[0, 1], inertia[1, 1], *arm.h(q, qdot),
                    m_rate[0, 0], m_rate[0, 1], m_rate[1, 1], *arm.h_dot(q, qdot, qddot))
        assert terms == pytest.approx(expected, rel=1e-14, abs=1e-12)


def assert_relative(actual, expected, rtol=1e-12):
    """Equal to rtol relative to the largest entry of expected (entries near zero have no digits)."""
    np.testing.assert_allclose(actual, expected, rtol=rtol, atol=rtol * np.abs(expected).max())


@needs_pinocchio
@pytest.mark.parametrize("path", [PAPER_URDF, SIX_JOINT_URDF], ids=["two_link_urdf", "six_joint_urdf"])
def test_dynamics_terms_are_pinocchios_separate_functions(path):
    """The one-pass dynamics_terms against crba, nonLinearEffects, computeCoriolisMatrix (C + C^T)
    and the RNEA derivatives, each on a Data of its own, and solve_inertia against a dense solve."""
    import pinocchio as pin

    model = urdf_model(path)
    reference, data = model.pinocchio_model, model.pinocchio_model.createData()
    zero = np.zeros(model.n_joints)
    for q, qdot, qddot in random_states(model.n_joints, 100, seed=13):
        inertia, h, m_rate, h_rate = (np.array(x) for x in model.dynamics_terms(q, qdot, qddot))
        expected_inertia = np.triu(pin.crba(reference, data, q))
        expected_inertia += np.triu(expected_inertia, 1).T
        coriolis = pin.computeCoriolisMatrix(reference, data, q, qdot)
        dh_dq, dh_dqdot, _ = pin.computeRNEADerivatives(reference, data, q, qdot, zero)
        assert_relative(inertia, expected_inertia)
        assert_relative(h, pin.nonLinearEffects(reference, data, q, qdot))
        assert_relative(m_rate, coriolis + coriolis.T)
        assert_relative(h_rate, dh_dq @ qdot + dh_dqdot @ qddot)
        rhs = qddot * 3.0
        assert_relative(model.solve_inertia(rhs), np.linalg.solve(expected_inertia, rhs))


@needs_pinocchio
def test_solve_inertia_keeps_the_last_dynamics_terms_state():
    """The factors solve_inertia uses survive the other methods' passes (they write data.M)."""
    model = urdf_model(SIX_JOINT_URDF)
    (q, qdot, qddot), (q_other, qdot_other, qddot_other) = random_states(6, 2, seed=5)
    inertia = model.dynamics_terms(q, qdot, qddot)[0].copy()
    model.M(q_other), model.h(q_other, qdot_other), model.M_dot(q_other, qdot_other)
    model.h_dot(q_other, qdot_other, qddot_other), model.G(q_other)
    assert_relative(model.solve_inertia(qddot), np.linalg.solve(inertia, qddot))


@needs_pinocchio
def test_rotor_inertias_read_from_transmissions():
    from controller.urdf_model import reflected_rotor_inertias

    assert reflected_rotor_inertias(PAPER_URDF) == {"joint1": 5.0, "joint2": 5.0}
    six = reflected_rotor_inertias(SIX_JOINT_URDF)  # rotor inertia * gear ratio 100 squared
    assert six["shoulder_yaw"] == pytest.approx(6e-5 * 100**2)
    assert six["wrist_roll"] == pytest.approx(1e-5 * 100**2)


def test_missing_pinocchio_names_the_extra(monkeypatch):
    from controller.urdf_model import UrdfModel

    monkeypatch.setitem(sys.modules, "pinocchio", None)  # makes `import pinocchio` fail
    with pytest.raises(ImportError, match=r"sofntsm-hil\[urdf\]"):
        UrdfModel(PAPER_URDF)


def test_two_link_chain_points_by_hand():
    arm = dataclasses.replace(TwoLinkArm.paper_nominal(), l1=1.0, l2=0.85)
    poses = np.array([[0.0, 0.0], [math.pi / 2, 0.0], [0.0, math.pi / 2], [math.pi, -math.pi / 2]])
    elbows = [(1.0, 0.0), (0.0, 1.0), (1.0, 0.0), (-1.0, 0.0)]
    tips = [(1.85, 0.0), (0.0, 1.85), (1.0, 0.85), (-1.0, 0.85)]
    points = arm.joint_positions(poses)
    assert points.shape == (4, 3, 3)
    for k in range(len(poses)):
        np.testing.assert_allclose(points[k], [(0, 0, 0), (*elbows[k], 0), (*tips[k], 0)], atol=1e-12)
        np.testing.assert_array_equal(arm.joint_positions(poses[k]), points[k])  # one sample alike


@needs_pinocchio
def test_urdf_chain_points_are_pinocchios_placements():
    import pinocchio as pin

    model = urdf_model(SIX_JOINT_URDF)
    reference = pin.buildModelFromUrdf(str(SIX_JOINT_URDF))
    data = reference.createData()
    samples = np.random.default_rng(4).uniform(-math.pi, math.pi, (5, 6))
    points = model.joint_positions(samples)
    assert points.shape == (5, 7, 3)
    for qk, chain in zip(samples, points):
        pin.forwardKinematics(reference, data, qk)
        pin.updateFramePlacements(reference, data)
        for j, name in enumerate(model.joint_names):
            np.testing.assert_allclose(chain[j], data.oMf[reference.getFrameId(name)].translation, atol=1e-12)
        flange = data.oMf[reference.getFrameId("flange")]  # the last link; its mass 0.04 m along its x
        np.testing.assert_allclose(chain[-1], flange.act(np.array([0.04, 0.0, 0.0])), atol=1e-12)


@needs_pinocchio
def test_urdf_two_link_chain_is_the_analytic_one_in_its_plane():
    """two_link_paper.urdf turns the arm's plane onto world x-z (its y up is world z)."""
    analytic, urdf = TwoLinkArm.paper_nominal(), urdf_model(PAPER_URDF)
    q = np.random.default_rng(5).uniform(-math.pi, math.pi, (20, 2))
    planar, spatial = analytic.joint_positions(q), urdf.joint_positions(q)
    np.testing.assert_allclose(spatial[..., [0, 2]], planar[..., :2], atol=1e-12)
    np.testing.assert_allclose(spatial[..., 1], 0.0, atol=1e-12)


@needs_pinocchio
def test_a_urdf_model_pickles_as_its_file():
    import pickle

    model = urdf_model(SIX_JOINT_URDF)
    copy = pickle.loads(pickle.dumps(model))
    q = np.linspace(-1.0, 1.0, 6)
    np.testing.assert_array_equal(copy.M(q), model.M(q))
    np.testing.assert_array_equal(copy.joint_positions(q), model.joint_positions(q))
