"""scenarios/six_joint.toml's RK4 step (max_step_s) is fine enough: its closed-loop run (SOFNTSM,
through the first two moves, the payload's pick-up and the friction's reversals) keeps the true
positions within 1e-7 rad of a run with steps ten times shorter, far below the 1e-4 rad of encoder
noise the scenario adds."""

import dataclasses
from pathlib import Path

import numpy as np

from core.scenario import load_scenario
from sofntsm.run import run_direct

SIX_JOINT = Path(__file__).parents[3] / "scenarios" / "six_joint.toml"


def true_positions(scenario):
    return np.asarray(run_direct(scenario, "sofntsm").result.trace["q_true"])


def test_the_scenarios_step_is_within_1e7_rad_of_one_ten_times_shorter():
    scenario = load_scenario(SIX_JOINT).with_duration(4.0)
    step = scenario.plant_parameters["max_step"]
    assert step >= 5e-4  # the step this test vouches for: 2 per period or fewer
    finer = dataclasses.replace(scenario, plant_parameters={**scenario.plant_parameters, "max_step": step / 10})
    q, q_fine = true_positions(scenario), true_positions(finer)
    assert np.abs(q_fine - q).max() <= 1e-7
    assert np.abs(q_fine - q_fine[0]).max() > 0.5  # rad: the arm does move
