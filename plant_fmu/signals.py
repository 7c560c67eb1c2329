"""Which variables of a plant FMU carry the joints' signals, found in its model description.

The convention (FMI 2 and FMI 3 alike):

- Inputs ``tau`` (commanded joint torque) and ``tau_ext`` (external torque), outputs ``q``, ``qdot``,
  ``qddot`` and ``tau_d`` (the disturbance torque the plant applied), one value per joint.
- A signal is either scalar variables named ``<signal><j>`` for j = 1..n, consecutive (``q1``,
  ``q2``, ...), or, in FMI 3, one array variable named ``<signal>`` with one dimension, whose size
  is its ``start`` or the start of the structural parameter its ``valueReference`` names. Both
  give an ordered tuple of value references and a count of values, which is all a get/set call
  needs: the wrapper's buffers do not care which form a signal has.
- The joint count n is the size of ``q``; every other signal must have n values.
- Every other scalar floating-point output (the two-link FMU's ``m2_actual``) is an extra, read at
  each step and reported by name.
- Units are the variables' ``unit`` attribute, or their declared type's.

A model description lacking any of this is one PlantError naming the missing variable. The
functions here take FMPy's parsed ModelDescription, so they can be tried on any modelDescription.xml
without instantiating an FMU."""

from __future__ import annotations

import re
from dataclasses import dataclass

from .errors import PlantError

INPUT_SIGNALS = ("tau", "tau_ext")
OUTPUT_SIGNALS = ("q", "qdot", "qddot", "tau_d")
_FLOAT_TYPES = ("Float64", "Float32", "Real")


@dataclass(frozen=True)
class Signal:
    name: str  # the signal ("q") or, for an extra, the variable's name ("m2_actual")
    value_references: tuple[int, ...]  # scalars: one per value; an FMI 3 array: its one reference
    size: int  # number of values
    unit: str  # "" where the model description gives none


@dataclass(frozen=True)
class PlantSignals:
    n_joints: int
    inputs: tuple[Signal, ...]  # INPUT_SIGNALS, in that order
    outputs: tuple[Signal, ...]  # OUTPUT_SIGNALS, in that order, then the extras
    extras: tuple[str, ...]  # names of the extra outputs, in the order they are read

    @property
    def units(self) -> dict[str, str]:
        return {s.name: s.unit for s in self.inputs + self.outputs}


def _unit(variable) -> str:
    if variable.unit:
        return variable.unit
    declared = variable.declaredType
    return (declared.unit or "") if declared is not None else ""


def _array_size(variable, by_reference: dict) -> int:
    if len(variable.dimensions) != 1:
        raise PlantError(f"model description: array {variable.name} has {len(variable.dimensions)} "
                         "dimensions; a joint signal has one")
    dimension = variable.dimensions[0]
    if dimension.start is not None:
        return int(dimension.start)
    size_variable = by_reference.get(dimension.valueReference)
    if size_variable is None or size_variable.start is None:
        raise PlantError(f"model description: the size of array {variable.name} refers to value reference "
                         f"{dimension.valueReference}, which names no variable with a start value")
    return int(size_variable.start)


def _find(name: str, causality: str, variables: dict, by_reference: dict, n: int | None) -> Signal:
    """The signal `name` as an FMI 3 array or as scalars name1..nameN; n None: as many as there are."""
    array = variables.get(name)
    if array is not None and array.dimensions:
        if array.causality != causality:
            raise PlantError(f"model description: {name} is an {array.causality}, not an {causality}")
        size = _array_size(array, by_reference)
        if n is not None and size != n:
            raise PlantError(f"model description: array {name} has {size} values, not one per joint ({n})")
        return Signal(name, (array.valueReference,), size, _unit(array))
    pattern = re.compile(rf"{re.escape(name)}([1-9][0-9]*)")
    indices = sorted(int(m.group(1)) for v in variables if (m := pattern.fullmatch(v)))
    count = n if n is not None else len(indices)
    for j in range(1, max(count, 1) + 1):
        if j not in indices:
            raise PlantError(f"model description: no {causality} {name}{j}"
                             + (f" (nor an array {name})" if j == 1 else ""))
    if indices[-1] > count:
        raise PlantError(f"model description: {name}{indices[-1]} is beyond the {count} joints q gives")
    found = [variables[f"{name}{j}"] for j in range(1, count + 1)]
    for v in found:
        if v.causality != causality:
            raise PlantError(f"model description: {v.name} is an {v.causality}, not an {causality}")
    units = {_unit(v) for v in found}
    return Signal(name, tuple(v.valueReference for v in found), count, units.pop() if len(units) == 1 else "")


def discover_signals(model_description) -> PlantSignals:
    """The joint signals and extras of the FMU the model description (FMPy's) describes."""
    variables = {v.name: v for v in model_description.modelVariables}
    by_reference = {v.valueReference: v for v in model_description.modelVariables}
    q = _find("q", "output", variables, by_reference, None)
    n = q.size
    inputs = tuple(_find(name, "input", variables, by_reference, n) for name in INPUT_SIGNALS)
    outputs = (q,) + tuple(_find(name, "output", variables, by_reference, n) for name in OUTPUT_SIGNALS[1:])
    claimed = {vr for s in inputs + outputs for vr in s.value_references}
    extras = tuple(Signal(v.name, (v.valueReference,), 1, _unit(v)) for v in model_description.modelVariables
                   if v.causality == "output" and v.type in _FLOAT_TYPES and not v.dimensions
                   and v.valueReference not in claimed)
    return PlantSignals(n, inputs, outputs + extras, tuple(s.name for s in extras))
