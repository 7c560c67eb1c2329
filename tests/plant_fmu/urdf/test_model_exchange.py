"""FMI 3 model exchange: FMPy's CVODE integrating the URDF FMU's derivatives cross-checks the FMU's
own fixed-step RK4 co-simulation (disturbance at every stage, a time event between communication
points) to 1e-6 rad over 5 s."""

import numpy as np
from fmpy import read_model_description, simulate_fmu

from plant_fmu.plant import PlantFmu
from tests.plant_fmu.urdf.conftest import SIX_JOINT_ARM

DT, DURATION, OUTPUT_INTERVAL = 1e-3, 5.0, 0.01  # s
PARAMETERS = {"q2_start": 1.3, "q3_start": 0.2, "q5_start": 0.4, "qdot1_start": 0.5,
              "d2_amp1": 3.0, "d2_omega1": 20.0, "d4_offset": 0.2,
              "load_change": True, "t_load": 2.0005, "payload_mass": 1.0, "payload_com_x": 0.05}


def test_states_are_q_and_qdot(urdf_fmu):
    description = read_model_description(urdf_fmu(SIX_JOINT_ARM, 3))
    assert description.modelExchange is not None
    derivatives = [(d.variable.name, d.variable.derivative.name) for d in description.derivatives]
    assert derivatives == [("qdot", "q"), ("qddot", "qdot")]


def test_cvode_cross_checks_the_rk4_co_simulation(urdf_fmu):
    path = urdf_fmu(SIX_JOINT_ARM, 3)
    result = simulate_fmu(path, fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-10,
                          stop_time=DURATION, output_interval=OUTPUT_INTERVAL, start_values=PARAMETERS,
                          output=["q", "payload_mass_actual"])
    every = round(OUTPUT_INTERVAL / DT)
    with PlantFmu(path) as plant:
        plant.set_parameters(PARAMETERS)
        rk4 = [plant.reset().q]
        for k in range(round(DURATION / DT)):
            state = plant.step(k * DT, DT, np.zeros(6))
            if (k + 1) % every == 0:
                rk4.append(state.q)
    t_out = np.arange(len(rk4)) * OUTPUT_INTERVAL
    rows = [int(np.argmin(np.abs(result["time"] - t))) for t in t_out]  # the event adds rows at t_load
    assert np.max(np.abs(result["time"][rows] - t_out)) < 1e-9
    assert np.max(np.abs(result["q"][rows] - np.array(rk4))) <= 1e-6
    assert result["payload_mass_actual"][rows][-1] == 1.0 and result["payload_mass_actual"][0] == 0.0
    assert np.ptp(np.array(rk4)[:, 0]) > 1.0  # rad: the arm moves far
