"""The co-simulation's RK4 (its disturbance at the stage times from one sine and cosine per block of
sub-steps, turned on by rotations) against RK4 written out here over the FMU's own model exchange
derivatives, which evaluate the eq. (24) disturbance by sin() at each stage time: the two agree to
1e-12 rad over 100 steps late in the paper's run, where the disturbance's angles are largest."""

import ctypes
import math

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi3 import FMU3Model

from plant_fmu.plant import PlantFmu
from tests.plant_fmu.arm_ode import PAPER_DISTURBANCE, ArmParameters, fmu_parameters

DT, MAX_STEP = 1e-3, 1e-4  # s: the communication step, the RK4 sub-step
START, STEPS = 4.8, 100  # s, steps
TAU = (8.0, 4.0)  # N m
TOLERANCE = 1e-12  # rad, rad/s
PARAMETERS = fmu_parameters(ArmParameters(disturbance=PAPER_DISTURBANCE, load_time=None)) | {"max_step": MAX_STEP}


class Derivatives:
    """f(t, x) of eq. (22) with the torques TAU, from the FMU's model exchange interface."""

    def __init__(self, path, tmp_path):
        description = read_model_description(path)
        variables = {v.name: v for v in description.modelVariables}
        self.fmu = FMU3Model(guid=description.guid, unzipDirectory=extract(path, tmp_path / "me"),
                             modelIdentifier=description.modelExchange.modelIdentifier, instanceName="stages")
        self.fmu.instantiate()
        for name, value in PARAMETERS.items():
            if variables[name].type == "Boolean":
                self.fmu.setBoolean([variables[name].valueReference], [value])
            else:
                self.fmu.setFloat64([variables[name].valueReference], [float(value)])
        self.fmu.enterInitializationMode(startTime=START)
        self.fmu.exitInitializationMode()
        self.fmu.enterContinuousTimeMode()
        self.fmu.setFloat64([variables["tau1"].valueReference, variables["tau2"].valueReference], list(TAU))
        self.x, self.dx = (ctypes.c_double * 4)(), (ctypes.c_double * 4)()

    def __call__(self, t: float, x: list[float]) -> list[float]:
        self.fmu.setTime(t)
        self.x[:] = x
        self.fmu.setContinuousStates(self.x, 4)
        self.fmu.getContinuousStateDerivatives(self.dx, 4)
        return self.dx[:]


def rk4_step(f: Derivatives, t_from: float, x: list[float]) -> list[float]:
    """One communication step as core.c integrates it: equal sub-steps, the same operations in order."""
    n_steps = math.ceil(DT / MAX_STEP * (1.0 - 1e-12))
    h = DT / n_steps
    for k in range(n_steps):
        t = t_from + k * h
        k1 = f(t, x)
        k2 = f(t + 0.5 * h, [x[i] + 0.5 * h * k1[i] for i in range(4)])
        k3 = f(t + 0.5 * h, [x[i] + 0.5 * h * k2[i] for i in range(4)])
        k4 = f(t + h, [x[i] + h * k3[i] for i in range(4)])
        x = [x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) for i in range(4)]
    return x


def test_cosimulation_rk4_matches_rk4_over_model_exchange_derivatives(fmu3, tmp_path):
    f = Derivatives(fmu3, tmp_path)
    try:
        with PlantFmu(fmu3) as plant:
            plant.set_parameters(PARAMETERS)
            state = plant.reset(START)
            x = [*state.q.tolist(), *state.qdot.tolist()]
            worst = 0.0
            for k in range(STEPS):
                t = START + k * DT
                state = plant.step(t, DT, TAU)
                x = rk4_step(f, t, x)
                worst = max(worst, float(np.abs(np.concatenate([state.q, state.qdot]) - x).max()))
    finally:
        f.fmu.freeInstance()
    assert abs(x[0] - PARAMETERS["q1_start"]) > 1e-3
    assert worst < TOLERANCE, worst
