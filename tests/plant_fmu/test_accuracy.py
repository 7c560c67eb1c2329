"""The FMU against an independent high-accuracy solution of eq. (22), through the project's wrapper."""

import dataclasses

import numpy as np
import pytest

from plant_fmu.plant import PlantFmu
from tests.plant_fmu.arm_ode import PAPER_DISTURBANCE, ArmParameters, fmu_parameters, solve

DT = 1e-3  # s, communication step
T_GRID = np.arange(5001) * DT
TOLERANCE = 1e-7  # rad
PAPER_ARM = ArmParameters(disturbance=PAPER_DISTURBANCE, load_time=2.0)


def prescribed_torque(k: int) -> tuple[float, float]:
    """A torque that changes every communication step (N m), held over the step."""
    t = T_GRID[k]
    return 14.0 + 4.0 * np.sin(1.3 * t), 6.0 * np.cos(0.7 * t)


def run_fmu(path, arm: ArmParameters, tau_ext_of_step=lambda k: (0.0, 0.0)) -> np.ndarray:
    with PlantFmu(path) as plant:
        plant.set_parameters(fmu_parameters(arm))
        states = [plant.reset()]
        for k in range(len(T_GRID) - 1):
            states.append(plant.step(T_GRID[k], DT, prescribed_torque(k), tau_ext_of_step(k)))
    return np.array([s.q for s in states])


@pytest.fixture(scope="module")
def reference_q():
    return solve(PAPER_ARM, T_GRID, prescribed_torque)[:, :2]


def test_fmu_matches_independent_solution(any_fmu, reference_q):
    _, path = any_fmu
    q = run_fmu(path, PAPER_ARM)
    assert np.abs(q - reference_q).max() < TOLERANCE


@pytest.mark.parametrize("dropped", ["disturbance", "load change", "100 Hz term sampled once per step"])
def test_comparison_detects_a_dropped_effect(fmu3, reference_q, dropped):
    """The tolerance is tight enough that the comparison above fails when an effect goes missing."""
    if dropped == "disturbance":
        q = run_fmu(fmu3, dataclasses.replace(PAPER_ARM, disturbance=((), ())))
    elif dropped == "load change":
        q = run_fmu(fmu3, dataclasses.replace(PAPER_ARM, load_time=None))
    else:
        slow_terms = tuple(joint[:1] for joint in PAPER_DISTURBANCE)
        held_100hz = lambda k: (0.5 * np.sin(200 * np.pi * T_GRID[k]),) * 2
        q = run_fmu(fmu3, dataclasses.replace(PAPER_ARM, disturbance=slow_terms), held_100hz)
    assert np.abs(q - reference_q).max() > 100 * TOLERANCE


def test_load_change_splits_the_step_exactly(fmu3):
    """A load change in the middle of a communication step gives what two steps meeting at it give."""
    arm = dataclasses.replace(PAPER_ARM, load_time=0.0105)
    with PlantFmu(fmu3) as plant:
        plant.set_parameters(fmu_parameters(arm))
        plant.reset()
        one_step = plant.step(0.0, 0.02, (1.0, 2.0))
        plant.reset()
        plant.step(0.0, 0.0105, (1.0, 2.0))
        two_steps = plant.step(0.0105, 0.0095, (1.0, 2.0))
    assert one_step.extras["m2_actual"] == two_steps.extras["m2_actual"] == arm.m2_load
    np.testing.assert_allclose(one_step.q, two_steps.q, rtol=0, atol=1e-13)


def test_any_step_size_is_filled_with_sub_steps(fmu3, reference_q):
    """Communication steps that are not a multiple of max_step still land on the reference."""
    with PlantFmu(fmu3) as plant:
        plant.set_parameters(fmu_parameters(PAPER_ARM))
        plant.reset()
        # 0.37 ms then 0.63 ms: each pair ends on the 1 ms grid of the reference
        for k in range(100):
            t = k * DT
            plant.step(t, 0.37e-3, prescribed_torque(k))
            state = plant.step(t + 0.37e-3, DT - 0.37e-3, prescribed_torque(k))
    assert np.abs(state.q - reference_q[100]).max() < TOLERANCE
