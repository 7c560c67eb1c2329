"""The accelerations are the FMU's only outputs with direct feedthrough from the inputs (the model
description leaves their dependencies unstated: "depends on all"): read after setting the torques and
before any step, they are M(q)^-1 (tau + tau_ext + tau_d - C(q, qdot) qdot - G(q)) of eq. (22) at
that state, not the values of the last step."""

import numpy as np

from plant_fmu.plant import PlantFmu
from tests.plant_fmu.arm_ode import PAPER_DISTURBANCE, ArmParameters, acceleration, fmu_parameters

ARM = ArmParameters(disturbance=PAPER_DISTURBANCE, load_time=0.005)
NEW_TAU, NEW_TAU_EXT = (-7.5, 12.0), (0.25, -1.5)  # N m


def test_accelerations_follow_inputs_set_without_a_step(any_fmu):
    version, path = any_fmu
    with PlantFmu(path) as plant:
        fmu = plant._fmu
        vr = {v.name: v.valueReference for v in plant.model_description.modelVariables}
        set_real, get_real = (fmu.setFloat64, fmu.getFloat64) if version == 3 else (fmu.setReal, fmu.getReal)
        plant.set_parameters(fmu_parameters(ARM))
        plant.reset()
        for k in range(10):  # past the load change
            last = plant.step(k * 1e-3, 1e-3, (3.0, -1.0))
        set_real([vr[n] for n in ("tau1", "tau2", "tau_ext1", "tau_ext2")], [*NEW_TAU, *NEW_TAU_EXT])
        names = ("q1", "q2", "qdot1", "qdot2", "qddot1", "qddot2", "m2_actual")
        q1, q2, qd1, qd2, qdd1, qdd2, m2 = get_real([vr[n] for n in names])
    assert m2 == ARM.m2_load
    expected = acceleration(ARM, m2, last.t, np.array([q1, q2]), np.array([qd1, qd2]),
                            np.add(NEW_TAU, NEW_TAU_EXT))
    np.testing.assert_allclose([qdd1, qdd2], expected, rtol=1e-12, atol=1e-12)
    assert np.abs(expected - last.qddot).min() > 1.0  # the values of the last step would fail the comparison
