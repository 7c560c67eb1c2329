"""The URDF FMU's dynamics against Pinocchio's: qddot equals pinocchio.aba (with the URDF's damping and
friction as joint forces, its rotor inertias as armature) at random states and torques, and with a
payload at the flange; the energy of the undamped arm without torque is conserved."""

import numpy as np
import pytest

from plant_fmu.plant import PlantFmu
from tests.plant_fmu.urdf.conftest import MIXED_ARM, SIX_JOINT_ARM, pinocchio_model
from tests.plant_fmu.urdf.fmu_access import fmi3_instance

pin = pytest.importorskip("pinocchio")

SAMPLES = 1000
FRICTION_VELOCITY = 1e-3  # rad/s (m/s): the FMU parameter's start value


def random_state(model, rng):
    """Positions within the limits, velocities and torques of a few units."""
    lower = np.maximum(model.lowerPositionLimit, -3.0)
    upper = np.minimum(model.upperPositionLimit, 3.0)
    return rng.uniform(lower, upper), rng.uniform(-2, 2, model.nv), rng.uniform(-20, 20, model.nv)


def joint_forces(model, qdot, tau):
    """What the FMU applies to the joints: tau less the URDF's damping and (smoothed) Coulomb friction."""
    return tau - model.damping * qdot - model.friction * np.tanh(qdot / FRICTION_VELOCITY)


def fmu_qddot(fmu, vr, n, q, qdot, tau):
    """qddot the FMU computes in initialization mode, where its outputs follow what is set."""
    fmu.setFloat64([vr[f"q{j}_start"] for j in range(1, n + 1)], list(q))
    fmu.setFloat64([vr[f"qdot{j}_start"] for j in range(1, n + 1)], list(qdot))
    fmu.setFloat64([vr["tau"]], list(tau))
    return np.array(fmu.getFloat64([vr["qddot"]], nValues=n))


def twelve_joint_urdf(folder):
    """The longest chain the FMU takes: 12 joints, every third prismatic, axes and origins turning,
    random masses, centres of mass and inertias (positive definite), some damping."""
    rng = np.random.default_rng(12)
    parts = ['<robot name="twelve">', '<link name="l0"/>']
    for j in range(1, 13):
        kind = "prismatic" if j % 3 == 0 else "revolute"
        axis = " ".join(f"{x:.6f}" for x in rng.normal(size=3))
        rpy = " ".join(f"{x:.6f}" for x in rng.uniform(-1, 1, 3))
        a = rng.normal(size=(3, 3))
        inertia = 0.01 * (a @ a.T + np.eye(3))
        parts.append(f'<joint name="j{j}" type="{kind}"><parent link="l{j - 1}"/><child link="l{j}"/>'
                     f'<origin xyz="0.1 0.02 0.05" rpy="{rpy}"/><axis xyz="{axis}"/>'
                     f'<dynamics damping="{0.05 * (j % 2)}"/>'
                     '<limit lower="-3" upper="3" effort="100" velocity="5"/></joint>')
        com = " ".join(f"{x:.6f}" for x in rng.uniform(-0.05, 0.05, 3))
        parts.append(f'<link name="l{j}"><inertial><origin xyz="{com}"/><mass value="{rng.uniform(0.5, 3):.6f}"/>'
                     f'<inertia ixx="{inertia[0, 0]}" ixy="{inertia[0, 1]}" ixz="{inertia[0, 2]}" '
                     f'iyy="{inertia[1, 1]}" iyz="{inertia[1, 2]}" izz="{inertia[2, 2]}"/></inertial></link>')
    path = folder / "twelve_joints.urdf"
    path.write_text("".join(parts) + "</robot>")
    return path


@pytest.mark.parametrize("urdf", [MIXED_ARM, SIX_JOINT_ARM, "twelve"], ids=lambda p: getattr(p, "stem", p))
def test_qddot_equals_pinocchio_aba(urdf, urdf_fmu, tmp_path):
    if urdf == "twelve":
        urdf = twelve_joint_urdf(tmp_path)
    model = pinocchio_model(urdf)
    data = model.createData()
    assert np.any(model.damping > 0) == (urdf != SIX_JOINT_ARM)  # the damped arms are read as damped
    rng = np.random.default_rng(13)
    with fmi3_instance(urdf_fmu(urdf), tmp_path) as (fmu, vr):
        assert fmu.getUInt64([vr["n_joints"]]) == [model.nv]
        fmu.enterInitializationMode()
        worst = 0.0
        for _ in range(SAMPLES):
            q, qdot, tau = random_state(model, rng)
            expected = pin.aba(model, data, q, qdot, joint_forces(model, qdot, tau))
            got = fmu_qddot(fmu, vr, model.nv, q, qdot, tau)
            worst = max(worst, np.max(np.abs(got - expected)) / np.max(np.abs(expected)))
    assert worst <= 1e-9


def test_payload_at_the_flange_equals_pinocchio_with_the_payload(urdf_fmu, tmp_path):
    """After the load change the last body carries a point mass at payload_com (flange frame)."""
    model = pinocchio_model(MIXED_ARM)
    payload_mass, payload_com = 1.7, np.array([0.05, 0.12, -0.03])
    loaded = pinocchio_model(MIXED_ARM)
    loaded.inertias[loaded.njoints - 1] += pin.Inertia(payload_mass, payload_com, np.zeros((3, 3)))
    n = model.nv
    rng = np.random.default_rng(5)
    q, qdot, tau = random_state(model, rng)
    with fmi3_instance(urdf_fmu(MIXED_ARM), tmp_path) as (fmu, vr):
        fmu.setBoolean([vr["load_change"]], [True])
        fmu.setFloat64([vr[k] for k in ("t_load", "payload_mass", "payload_com_x", "payload_com_y", "payload_com_z")],
                       [0.0, payload_mass, *payload_com])
        fmu.enterInitializationMode()
        fmu_qddot(fmu, vr, n, q, qdot, tau)
        fmu.exitInitializationMode()  # the load change at t_load = 0 is handled here
        assert fmu.getFloat64([vr["payload_mass_actual"]]) == [payload_mass]
        fmu.setFloat64([vr["tau"]], list(tau))
        got = np.array(fmu.getFloat64([vr["qddot"]], nValues=n))
    forces = joint_forces(model, qdot, tau)
    expected = pin.aba(loaded, loaded.createData(), q, qdot, forces)
    assert np.max(np.abs(got - expected)) <= 1e-9 * np.max(np.abs(expected))
    unloaded = pin.aba(model, model.createData(), q, qdot, forces)
    assert np.max(np.abs(got - unloaded)) > 1e-3 * np.max(np.abs(expected))  # the payload does matter


def energy(model, data, q, qdot):
    """Kinetic (Pinocchio's crba has the rotor inertias on the diagonal) plus potential energy, J."""
    mass_matrix = pin.crba(model, data, q)
    mass_matrix = np.triu(mass_matrix) + np.triu(mass_matrix, 1).T
    return 0.5 * qdot @ mass_matrix @ qdot + pin.computePotentialEnergy(model, data, q)


def test_energy_is_conserved_without_torque_or_damping(urdf_fmu):
    model = pinocchio_model(SIX_JOINT_ARM)
    assert not np.any(model.damping) and not np.any(model.friction)
    data = model.createData()
    n, dt, duration = model.nv, 1e-3, 10.0
    q0, qdot0 = np.array([0.3, -0.8, 1.2, 0.5, -0.4, 0.9]), np.array([1.0, -0.5, 0.8, 2.0, -1.5, 3.0])
    with PlantFmu(urdf_fmu(SIX_JOINT_ARM)) as plant:
        plant.set_parameters({f"q{j + 1}_start": q0[j] for j in range(n)}
                             | {f"qdot{j + 1}_start": qdot0[j] for j in range(n)} | {"max_step": 1e-4})
        state = plant.reset()
        energies, kinetic_peak = [energy(model, data, state.q, state.qdot)], 0.0
        for k in range(round(duration / dt)):
            state = plant.step(k * dt, dt, np.zeros(n))
            energies.append(energy(model, data, state.q, state.qdot))
            kinetic_peak = max(kinetic_peak, energies[-1] - pin.computePotentialEnergy(model, data, state.q))
    drift = np.max(np.abs(np.array(energies) - energies[0]))
    assert kinetic_peak > 1.0  # J: the arm swings, the energy it exchanges is the scale of the drift
    assert drift / kinetic_peak <= 1e-8, (drift, kinetic_peak)
