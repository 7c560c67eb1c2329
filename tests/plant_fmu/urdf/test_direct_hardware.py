"""A six-joint URDF arm through the generic core: DirectHardware learns n = 6 from the FMU, the
measured state and the diagnostics have six joints, and a gravity-compensating torque (Pinocchio's
RNEA) holds the arm where a zero torque lets it fall; disturbances reach the joint they name."""

import numpy as np
import pytest

from core.hardware import DirectHardware
from core.measurement import Identity
from plant_fmu.plant import PlantFmu
from tests.plant_fmu.urdf.conftest import SIX_JOINT_ARM, pinocchio_model

pin = pytest.importorskip("pinocchio")

PERIOD, PERIODS = 1e-3, 300  # s, control periods
Q0 = np.array([0.2, -0.6, 1.1, -0.4, 0.3, 0.5])  # rad


def run(hardware: DirectHardware, torque) -> np.ndarray:
    """Joint angles read each period, the torque computed from what was read."""
    hardware.start(0.0)
    angles = []
    for _ in range(PERIODS):
        sample = hardware.read()
        angles.append(sample.q)
        hardware.write(torque(sample.q, sample.qdot))
    hardware.stop()
    return np.array(angles)


@pytest.mark.parametrize("version", [3, 2])
def test_six_joint_arm_runs_through_direct_hardware(version, urdf_fmu):
    model = pinocchio_model(SIX_JOINT_ARM)
    data = model.createData()
    with PlantFmu(urdf_fmu(SIX_JOINT_ARM, version)) as plant:
        plant.set_parameters({f"q{j}_start": q for j, q in enumerate(Q0, start=1)})
        hardware = DirectHardware(plant, PERIOD, Identity())
        assert hardware.n_joints == plant.n_joints == 6
        assert plant.units["q"] == "rad" and plant.units["tau"] == "N.m"
        held = run(hardware, lambda q, qdot: pin.rnea(model, data, q, qdot, np.zeros(6)))
        diagnostics = hardware.diagnostics()
        assert {len(diagnostics[k]) for k in ("q_true", "qdot_true", "qddot_true", "tau_d")} == {6}
        fallen = run(hardware, lambda q, qdot: np.zeros(6))
    assert held.shape == (PERIODS, 6)
    assert np.max(np.abs(held - Q0)) < 1e-6  # rad: computed torque on the true model holds it
    assert np.max(np.abs(fallen[-1] - Q0)) > 1e-2  # rad: without it the arm falls


def test_disturbance_acts_on_the_joint_it_names(urdf_fmu):
    with PlantFmu(urdf_fmu(SIX_JOINT_ARM, 3)) as plant:
        plant.set_parameters({"d6_offset": 0.1, "d6_amp2": 0.4, "d6_omega2": 50.0, "d6_phase2": 0.3})
        plant.reset()
        state = plant.step(0.0, 0.01, np.zeros(6))
    expected = np.zeros(6)
    expected[5] = 0.1 + 0.4 * np.sin(50.0 * 0.01 + 0.3)
    np.testing.assert_allclose(state.tau_d, expected, rtol=0, atol=1e-15)
