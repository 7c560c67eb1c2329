"""A scenario's [plant] onto a plant FMU, checked against what that FMU offers: its joint count
against the scenario's model, the parameter names against the FMU's parameters, the values by
the FMU itself (at a reset). Each problem is one ScenarioError naming the scenario key."""

from __future__ import annotations

import re

from plant_fmu.plant import PlantFmu, PlantParameterError
from core.scenario import Scenario, ScenarioError

_SINUSOID = re.compile(r"d([0-9]+)_(amp|omega|phase)([0-9]+)")


def configure_plant(plant: PlantFmu, scenario: Scenario) -> None:
    """Set the scenario's plant parameters (none left from a scenario before: a plant reused across
    runs is as fresh) and reset the plant once, so that every value is checked before anything runs."""
    if plant.n_joints != scenario.n_joints:
        raise ScenarioError(scenario.path, "model", f"has {scenario.n_joints} joints, the plant FMU "
                                                    f"{plant.fmu_path.name} has {plant.n_joints}")
    known = set(plant.parameter_names)
    for name in scenario.plant_parameters:
        if name not in known:
            raise ScenarioError(scenario.path, scenario.plant_keys.get(name, "plant"), _not_offered(name, known))
    try:
        plant.set_parameters(scenario.plant_parameters, replace=True)
        plant.reset()
    except PlantParameterError as error:
        raise ScenarioError(scenario.path, scenario.plant_keys.get(error.name, "plant"), str(error)) from None


def _not_offered(name: str, known: set[str]) -> str:
    sinusoid = _SINUSOID.fullmatch(name)
    if sinusoid:
        joint = sinusoid.group(1)
        terms = sum(1 for k in range(1, len(known) + 1) if f"d{joint}_amp{k}" in known)
        return (f"more sinusoid terms than the plant FMU offers for joint {joint} ({terms}: "
                f"d{joint}_amp1..d{joint}_amp{terms})")
    return f"unknown key: the plant FMU has no parameter {name!r} (its parameters: {', '.join(sorted(known))})"
