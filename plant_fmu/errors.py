"""What the plant FMU wrapper raises."""

from __future__ import annotations


class PlantError(RuntimeError):
    """The FMU refused a call, or its model description lacks what the wrapper needs; the message
    is the FMU's own, or names the variable, where there is one."""


class PlantParameterError(PlantError, ValueError):
    """A parameter mapping named an unknown variable or gave a value the FMU does not accept."""

    def __init__(self, name: str, problem: str):
        super().__init__(f"FMU parameter {name!r}: {problem}")
        self.name = name
