"""The FMU as tools other than this project's wrapper see it: a bare C importer that has no libm of its
own, FMPy's high-level simulate_fmu, and the declarations in modelDescription.xml."""

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from plant_fmu.build import binary_path_in_fmu, build_fmu
from plant_fmu.plant import PlantFmu
from tests.plant_fmu.arm_ode import PAPER_DISTURBANCE, ArmParameters, fmu_parameters

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="ELF binary and dlopen host")

HOST_SOURCE = Path(__file__).with_name("c_host.c")
HOST_STEPS, HOST_DT, HOST_TAU1 = 50, 1e-3, 3.5  # steps, s, N m


@pytest.fixture(scope="module")
def c_host(tmp_path_factory):
    """c_host.c built with cc and -ldl but without -lm."""
    host = tmp_path_factory.mktemp("host") / "c_host"
    command = ["cc", "-std=c11", "-Wall", "-Werror", "-I", str(Path(fmpy.__file__).parent / "c-code"),
               str(HOST_SOURCE), "-o", str(host), "-ldl"]
    result = subprocess.run(command, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    return host


def extracted_binary(fmu_path: Path, version: int, directory: Path) -> Path:
    with zipfile.ZipFile(fmu_path) as archive:
        return Path(archive.extract(binary_path_in_fmu(version), directory))


@linux_only
def test_binary_names_libm_as_needed(any_fmu, tmp_path):
    version, path = any_fmu
    dynamic = subprocess.run(["readelf", "-d", str(extracted_binary(path, version, tmp_path))],
                             capture_output=True, text=True, check=True).stdout
    needed = [line for line in dynamic.splitlines() if "(NEEDED)" in line]
    assert any("[libm.so" in line for line in needed), dynamic


@linux_only
def test_c_host_without_libm_loads_and_steps_the_fmu(any_fmu, c_host, tmp_path):
    """dlopen(RTLD_NOW) fails with "undefined symbol: sincos" unless the binary brings libm; q1 after
    the host's steps is the one PlantFmu gives for the same steps."""
    version, path = any_fmu
    description = read_model_description(path)
    vr = {v.name: v.valueReference for v in description.modelVariables}
    result = subprocess.run([str(c_host), str(version), str(extracted_binary(path, version, tmp_path)),
                             description.guid, str(vr["tau1"]), str(vr["q1"]), str(HOST_STEPS), repr(HOST_DT),
                             repr(HOST_TAU1)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    with PlantFmu(path) as plant:
        plant.reset()
        for k in range(HOST_STEPS):
            state = plant.step(k * HOST_DT, HOST_DT, (HOST_TAU1, 0.0))
    assert float(result.stdout) == state.q[0]


def test_fmi2_declares_its_own_memory_management():
    """The FMU allocates with malloc, never with the importer's allocateMemory callback."""
    description = read_model_description(build_fmu(2))
    assert description.coSimulation.canNotUseMemoryManagementFunctions is True


# SI base-unit exponents (kg, m, s, rad) each unit of the FMU must declare
EXPECTED_BASE_UNITS = {
    "s": dict(s=1), "kg": dict(kg=1), "m": dict(m=1), "kg.m2": dict(kg=1, m=2), "m/s2": dict(m=1, s=-2),
    "rad": dict(rad=1), "rad/s": dict(rad=1, s=-1), "rad/s2": dict(rad=1, s=-2), "N.m": dict(kg=1, m=2, s=-2),
}


def test_every_unit_has_its_si_base_unit(any_fmu):
    _, path = any_fmu
    description = read_model_description(path)
    used = {v.unit for v in description.modelVariables if v.unit}
    units = {u.name: u for u in description.unitDefinitions}
    assert used <= set(units)
    assert set(units) == set(EXPECTED_BASE_UNITS)
    for name, exponents in EXPECTED_BASE_UNITS.items():
        base = units[name].baseUnit
        assert base is not None, name
        declared = {k: getattr(base, k) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad") if getattr(base, k)}
        assert declared == exponents, name
        assert (base.factor, base.offset) == (1.0, 0.0), name


# --- FMPy's simulate_fmu: for co-simulation the communication step is output_interval -----------------------

SIM_ARM = ArmParameters(disturbance=PAPER_DISTURBANCE, load_time=2.0)
SIM_DT, SIM_STOP = 1e-3, 5.0  # s
SIM_T = np.arange(round(SIM_STOP / SIM_DT) + 1) * SIM_DT
SIM_TAU = np.column_stack([14.0 + 4.0 * np.sin(1.3 * SIM_T), 6.0 * np.cos(0.7 * SIM_T)])  # N m, held per 1 ms step


@pytest.fixture(scope="module")
def own_stepping(fmu3):
    """q every 1 ms from the project's own stepping (PlantFmu), the torque held over each step."""
    with PlantFmu(fmu3) as plant:
        plant.set_parameters(fmu_parameters(SIM_ARM))
        q = [plant.reset().q]
        q += [plant.step(SIM_T[k], SIM_DT, SIM_TAU[k]).q for k in range(len(SIM_T) - 1)]
    return np.array(q)


def simulate(path, **step_options):
    signal = np.array([(t, *tau, 0.0, 0.0) for t, tau in zip(SIM_T, SIM_TAU)],
                      dtype=[("time", float), ("tau1", float), ("tau2", float), ("tau_ext1", float), ("tau_ext2", float)])
    result = simulate_fmu(path, stop_time=SIM_STOP, start_values=fmu_parameters(SIM_ARM), input=signal,
                          output=["q1", "q2"], **step_options)
    rows = np.rint(result["time"] / SIM_DT).astype(int)
    return rows, np.column_stack([result["q1"], result["q2"]])


def test_simulate_fmu_at_1_ms_needs_output_interval(any_fmu, own_stepping):
    """As the README says: output_interval=1e-3 runs 1 ms communication steps and agrees with PlantFmu;
    step_size=1e-3 is ignored for co-simulation and FMPy takes 8 ms steps (5 s / 1000 points, doubled
    from the default experiment's 1 ms), which sample the torque 8 times less often."""
    _, path = any_fmu
    rows, q = simulate(path, output_interval=SIM_DT)
    assert np.allclose(np.diff(rows), 1)
    assert np.abs(q - own_stepping[rows]).max() < 1e-9

    rows, q = simulate(path, step_size=SIM_DT)
    assert np.allclose(np.diff(rows), 8)
    assert np.abs(q - own_stepping[rows]).max() > 1e-3
