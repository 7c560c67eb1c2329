"""A plant FMU reused across scenarios (compare, a study's worker) keeps nothing of the one before:
configuring it for a scenario puts every parameter that scenario does not set back at its start."""

from pathlib import Path

import numpy as np

from core.scenario import load_scenario
from plant_fmu.plant import PlantFmu
from sofntsm.run import run_direct

PAPER = (Path(__file__).parents[2] / "scenarios" / "paper.toml").resolve()


def test_a_reused_plant_is_configured_afresh(tmp_path):
    quiet = tmp_path / "quiet.toml"  # joint 2's disturbance of the paper is not set here: the FMU's start (none)
    quiet.write_text(f'include = "{PAPER}"\n[scenario]\nduration_s = 0.3\n'
                     '[[plant.disturbance]]\njoint = 1\noffset = 0.5\n')
    paper, quiet = load_scenario(PAPER).with_duration(0.3), load_scenario(quiet)
    assert any(name.startswith("d2_") for name in paper.plant_parameters)
    assert not any(name.startswith("d2_") for name in quiet.plant_parameters)
    fresh = run_direct(quiet, "sofntsm").result.trace
    with PlantFmu() as plant:
        run_direct(paper, "sofntsm", plant=plant)
        reused = run_direct(quiet, "sofntsm", plant=plant).result.trace
    assert np.array_equal(reused["tau_d"], fresh["tau_d"]) and not fresh["tau_d"][:, 1].any()
    assert np.array_equal(reused["q_true"], fresh["q_true"])
