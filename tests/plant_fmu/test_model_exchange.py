"""FMI 3 model exchange of the two-link FMU: FMPy's CVODE integrating the FMU's derivatives (the
eq. (24) disturbance inside them, the load change a time event) cross-checks the FMU's own RK4
co-simulation over the paper's 5 s to 1e-6 rad, with a torque that changes every communication step;
the same check catches a disturbance amplitude off by 1 % and a load change 1 ms late."""

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from plant_fmu.plant import PlantFmu
from tests.plant_fmu.arm_ode import PAPER_DISTURBANCE, ArmParameters, fmu_parameters

DT, DURATION = 1e-3, 5.0  # s: the paper's run, its communication step
OUTPUT_EVERY = 10  # communication steps between the compared samples
TOLERANCE = 1e-6  # rad
PAPER = fmu_parameters(ArmParameters(disturbance=PAPER_DISTURBANCE, load_time=2.0))


def torque(t: float) -> tuple[float, float]:
    """N m, held over the communication step that starts at t (as a controller's torque is)."""
    return 8.0 + 3.0 * np.sin(2.0 * t), 4.0 * np.cos(3.0 * t)


def torque_signal() -> np.ndarray:
    """torque() as FMPy's input: each value from its step's start to its end (a repeated time is a
    jump, an input event for the ODE solver), the external torques zero."""
    n = round(DURATION / DT)
    points = np.arange(n + 1) * DT  # a step's end is the next one's start, the same float
    signal = np.zeros(2 * n, dtype=[("time", float), ("tau1", float), ("tau2", float), ("tau_ext1", float),
                                    ("tau_ext2", float)])
    signal["time"] = np.repeat(points, 2)[1:-1]
    values = np.array([torque(t) for t in points[:-1]])
    signal["tau1"], signal["tau2"] = np.repeat(values[:, 0], 2), np.repeat(values[:, 1], 2)
    return signal


@pytest.fixture(scope="module")
def rk4_q(fmu3) -> np.ndarray:
    """q (rad) of the co-simulation every OUTPUT_EVERY steps from t = 0."""
    with PlantFmu(fmu3) as plant:
        plant.set_parameters(PAPER)
        q = [plant.reset().q]
        for k in range(round(DURATION / DT)):
            state = plant.step(k * DT, DT, torque(k * DT))
            if (k + 1) % OUTPUT_EVERY == 0:
                q.append(state.q)
    return np.array(q)


def cvode(path, parameters: dict) -> dict[str, np.ndarray]:
    """q (rad) and m2_actual (kg) at the rk4_q sample times, by CVODE on the model exchange interface."""
    interval = OUTPUT_EVERY * DT
    result = simulate_fmu(path, fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-10,
                          stop_time=DURATION, output_interval=interval, start_values=parameters,
                          input=torque_signal(), output=["q1", "q2", "m2_actual"])
    t_out = np.arange(round(DURATION / interval) + 1) * interval
    rows = [int(np.argmin(np.abs(result["time"] - t))) for t in t_out]  # events add rows between them
    assert np.max(np.abs(result["time"][rows] - t_out)) < 1e-9
    return {"q": np.column_stack([result["q1"][rows], result["q2"][rows]]), "m2_actual": result["m2_actual"][rows]}


def test_the_states_are_q_and_qdot(fmu3):
    description = read_model_description(fmu3)
    assert description.modelExchange is not None and description.coSimulation is not None
    derivatives = [(d.variable.name, d.variable.derivative.name) for d in description.derivatives]
    assert derivatives == [("qdot1", "q1"), ("qdot2", "q2"), ("qddot1", "qdot1"), ("qddot2", "qdot2")]


def test_cvode_cross_checks_the_rk4_co_simulation(fmu3, rk4_q):
    solution = cvode(fmu3, PAPER)
    assert np.max(np.abs(solution["q"] - rk4_q)) <= TOLERANCE
    assert solution["m2_actual"][0] == 1.5 and solution["m2_actual"][-1] == 2.0  # the load changed
    assert np.min(np.ptp(rk4_q, axis=0)) > 1.0  # rad: both joints move far


@pytest.mark.parametrize("wrong", [{"d1_amp2": 0.495}, {"t_load": 2.001}], ids=["100 Hz amplitude", "load time"])
def test_the_cross_check_catches_a_model_that_differs(fmu3, rk4_q, wrong):
    solution = cvode(fmu3, {**PAPER, **wrong})
    assert np.max(np.abs(solution["q"] - rk4_q)) > TOLERANCE
