"""A scenario's [plant] onto a plant FMU, checked against what that FMU offers: its joint count
against the scenario's model, the parameter names against the FMU's parameters, the values against
their declaration in its model description (type, min, max) and by the FMU itself (at a reset).
Each problem is one ScenarioError naming the scenario key."""

from __future__ import annotations

import math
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
    declared = {v.name: v for v in plant.model_description.modelVariables}
    for name, value in scenario.plant_parameters.items():
        key = scenario.plant_keys.get(name, "plant")
        if name not in known:
            raise ScenarioError(scenario.path, key, _not_offered(name, known))
        if problem := declared_value_problem(declared[name], value):
            where = "" if key.endswith(f".{name}") else f" (the FMU's {name})"  # plant.q0 sets q1_start, ...
            raise ScenarioError(scenario.path, key, problem + where)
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


_INTEGER_RANGES = {"Integer": 32, "Int8": 8, "Int16": 16, "Int32": 32, "Int64": 64,
                   "UInt8": 8, "UInt16": 16, "UInt32": 32, "UInt64": 64}  # FMI 2 and 3 integer types: bits


def declared_value_problem(variable, value: float | bool) -> str | None:
    """What is wrong with a value for an FMU variable by its declaration in modelDescription.xml (its
    type, its own or its declared type's min and max), None if nothing: a scenario's value is checked
    before the FMU sees it, and a bound the FMU declares is the one the scenario must keep."""
    kind = variable.type
    if kind == "Boolean":
        return None if isinstance(value, bool) else f"must be true or false, got {value!r}"
    if isinstance(value, bool):
        return f"must be a number, got {value!r}"
    if not math.isfinite(value):
        return f"must be finite, got {value!r}"
    if kind in _INTEGER_RANGES:
        if value != int(value):
            return f"must be an integer, got {value!r}"
        bits = _INTEGER_RANGES[kind]
        low, high = (0, 2**bits - 1) if kind.startswith("U") else (-2**(bits - 1), 2**(bits - 1) - 1)
        if not low <= value <= high:
            return f"must be within {low}..{high} ({kind}), got {value!r}"
    declared_type = getattr(variable, "declaredType", None)
    for bound, holds in (("min", lambda limit: value >= limit), ("max", lambda limit: value <= limit)):
        text = getattr(variable, bound, None) or getattr(declared_type, bound, None)
        if text is not None and not holds(float(text)):
            return f"must be {'>=' if bound == 'min' else '<='} {float(text):g} (the FMU's {bound}), got {value!r}"
    return None
