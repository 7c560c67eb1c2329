"""The URDF FMUs as FMI tools see them: fmpy validate clean and FMPy's simulate_fmu runs them (FMI 3
and 2); the FMI 3 signals are arrays sized by the structural parameter n_joints, the FMI 2 ones
scalars named as the two-link FMU's; both builds give the same trajectory; FMU states roll back."""

import subprocess
import sys

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from plant_fmu.plant import PlantFmu
from tests.plant_fmu.urdf.conftest import MIXED_ARM, SIX_JOINT_ARM

SIGNALS = ("tau", "tau_ext", "q", "qdot", "qddot", "tau_d")


@pytest.mark.parametrize("version", [3, 2])
@pytest.mark.parametrize("urdf", [MIXED_ARM, SIX_JOINT_ARM], ids=lambda p: p.stem)
def test_fmpy_validate_finds_no_problems(urdf, version, urdf_fmu):
    result = subprocess.run([sys.executable, "-m", "fmpy", "validate", str(urdf_fmu(urdf, version))],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "No problems found" in result.stdout


@pytest.mark.parametrize("version", [3, 2])
def test_fmpy_simulates_it(version, urdf_fmu):
    """FMPy's own driver, its start values from the model description: the arm falls from rest."""
    result = simulate_fmu(urdf_fmu(SIX_JOINT_ARM, version), stop_time=0.2, output_interval=0.01,
                          output=["q" if version == 3 else "q2"])
    q2 = result["q"][:, 1] if version == 3 else result["q2"]
    assert q2[0] == 0.0 and abs(q2[-1]) > 1e-3


def test_fmi3_signals_are_arrays_sized_by_n_joints(urdf_fmu):
    description = read_model_description(urdf_fmu(MIXED_ARM, 3))
    variables = {v.name: v for v in description.modelVariables}
    n_joints = variables["n_joints"]
    assert (n_joints.causality, n_joints.type, n_joints.start) == ("structuralParameter", "UInt64", "4")
    for name in SIGNALS:
        assert [d.valueReference for d in variables[name].dimensions] == [n_joints.valueReference]
        assert f"{name}1" not in variables
    # mixed joint types: positions in rad and m, no unit for the array, one per scalar in FMI 2
    assert variables["q"].unit is None and variables["q2_start"].unit == "m" and variables["q1_start"].unit == "rad"


def test_fmi2_signals_are_scalars_one_per_joint(urdf_fmu):
    names = {v.name for v in read_model_description(urdf_fmu(MIXED_ARM, 2)).modelVariables}
    for name in SIGNALS:
        assert {f"{name}{j}" for j in range(1, 5)} <= names and f"{name}5" not in names and name not in names
    assert "n_joints" not in names


def test_both_versions_give_the_same_trajectory(urdf_fmu):
    trajectories = []
    for version in (3, 2):
        with PlantFmu(urdf_fmu(MIXED_ARM, version)) as plant:
            assert plant.fmi_version == version and plant.n_joints == 4
            plant.set_parameters({"q2_start": 0.1, "qdot3_start": 1.0, "d1_amp1": 2.0, "d1_omega1": 30.0,
                                  "load_change": True, "t_load": 0.05, "payload_mass": 0.5})
            plant.reset()
            states = [plant.step(k * 1e-3, 1e-3, (3.0 * np.sin(k * 1e-3), -2.0, 0.5, 0.1)) for k in range(100)]
            trajectories.append(np.array([np.concatenate([s.q, s.qdot, s.qddot, s.tau_d]) for s in states]))
    np.testing.assert_array_equal(trajectories[0], trajectories[1])


@pytest.mark.parametrize("version", [3, 2])
def test_fmu_state_rolls_back_across_the_load_change(version, urdf_fmu):
    """A state saved before the load change, set back after it: the payload is gone again (it is part
    of the state), and the same steps give the same results; likewise through serialized bytes."""
    names = ("getFMUState", "setFMUState", "serializeFMUState", "deserializeFMUState", "freeFMUState") \
        if version == 3 else ("getFMUstate", "setFMUstate", "serializeFMUstate", "deSerializeFMUstate", "freeFMUstate")
    with PlantFmu(urdf_fmu(MIXED_ARM, version)) as plant:
        get, set_, serialize, deserialize, free = (getattr(plant._fmu, name) for name in names)
        plant.set_parameters({"load_change": True, "t_load": 0.0025, "payload_mass": 2.0, "qdot1_start": 0.5})
        plant.reset()
        plant.step(0.0, 1e-3, (1.0, 0.0, 0.0, 0.0))
        saved = get()
        first = [plant.step(k * 1e-3, 1e-3, (3.0, -2.0, 0.5, 0.2)) for k in (1, 2)]
        assert first[-1].extras["payload_mass_actual"] == 2.0
        for state in (saved, deserialize(serialize(saved))):
            set_(state)
            again = [plant.step(k * 1e-3, 1e-3, (3.0, -2.0, 0.5, 0.2)) for k in (1, 2)]
            assert again[0].extras["payload_mass_actual"] == 0.0
            for a, b in zip(first, again):
                np.testing.assert_array_equal(a.q, b.q)
                np.testing.assert_array_equal(a.qdot, b.qdot)
            if state is not saved:
                free(state)
        free(saved)


@pytest.mark.parametrize("version", [3, 2])
def test_the_arm_file_is_found_in_a_folder_with_a_space_and_a_percent(version, urdf_fmu, tmp_path):
    """FMI 2 gives the resources as a percent-encoded file: URI, FMI 3 as a path: both are read."""
    description = read_model_description(urdf_fmu(SIX_JOINT_ARM, version))
    unzipped = extract(urdf_fmu(SIX_JOINT_ARM, version), tmp_path / "un zipped 100%")
    kind = FMU3Slave if version == 3 else FMU2Slave
    fmu = kind(guid=description.guid, unzipDirectory=unzipped, modelIdentifier=description.coSimulation.modelIdentifier)
    fmu.instantiate()
    try:
        vr = {v.name: v.valueReference for v in description.modelVariables}
        if version == 3:
            qddot = fmu.getFloat64([vr["qddot"]], 6)
        else:
            qddot = fmu.getReal([vr[f"qddot{j}"] for j in range(1, 7)])
        assert np.max(np.abs(qddot)) > 1.0  # rad/s^2: the arm falls, its data were read
    finally:
        fmu.freeInstance()
