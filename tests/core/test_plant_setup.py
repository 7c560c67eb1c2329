"""A plant FMU reused across scenarios (compare, a study's worker) keeps nothing of the one before:
configuring it for a scenario puts every parameter that scenario does not set back at its start.
A value the FMU's model description declares out of bounds (min, max, type) is refused on its key."""

from pathlib import Path

import numpy as np
import pytest

from core.plant_setup import configure_plant
from core.scenario import ScenarioError, load_scenario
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


def _declare(plant: PlantFmu, name: str, **bounds: str) -> None:
    """Give a variable of the plant's model description bounds, as an FMU that declares them has."""
    variable = next(v for v in plant.model_description.modelVariables if v.name == name)
    for bound, value in bounds.items():
        setattr(variable, bound, value)


@pytest.mark.parametrize("text, name, bounds, key, problem", [
    ("[plant]\ng = 30.0\n", "g", {"max": "20"}, "plant.g", "must be <= 20 (the FMU's max), got 30.0"),
    ("[plant]\nm1 = 0.5\n", "m1", {"min": "1"}, "plant.m1", "must be >= 1 (the FMU's min), got 0.5"),
    ("[plant]\nq0 = [0.2, 3.5]\n", "q2_start", {"min": "-3.14", "max": "3.14"}, "plant.q0",
     "must be <= 3.14 (the FMU's max), got 3.5 (the FMU's q2_start)"),
])
def test_a_value_outside_what_the_fmu_declares_is_refused_on_its_key(tmp_path, text, name, bounds, key, problem):
    path = tmp_path / "bounded.toml"
    path.write_text(f'include = "{PAPER}"\n{text}')
    scenario = load_scenario(path)  # within the scenario's own bounds
    with PlantFmu() as plant:
        _declare(plant, name, **bounds)
        with pytest.raises(ScenarioError) as caught:
            configure_plant(plant, scenario)
    assert (caught.value.path, caught.value.key) == (path, key)
    assert caught.value.problem == problem


def test_a_value_within_what_the_fmu_declares_is_set(tmp_path):
    path = tmp_path / "bounded.toml"
    path.write_text(f'include = "{PAPER}"\n[plant]\ng = 9.0\n')
    with PlantFmu() as plant:
        _declare(plant, "g", min="0", max="20")
        configure_plant(plant, load_scenario(path))
        assert plant.reset().t == 0.0
