"""The FMU's variables, read from ``src/variables.def`` (the one place they are declared)."""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import cache
from pathlib import Path

SOURCE_DIR = Path(__file__).parent / "src"
VARIABLES_FILE = SOURCE_DIR / "variables.def"

_NUMBER = r"\s*([-+0-9.eE]+)\s*"
_BOUND = r"\s*(-?UNBOUNDED|[-+0-9.eE]+)\s*"  # UNBOUNDED: no bound (model.h)
_FLOAT64 = re.compile(
    rf'^FLOAT64\(\s*(\w+)\s*,\s*(\w+)\s*,{_NUMBER},{_BOUND},{_BOUND},\s*"([^"]*)"\s*,\s*"([^"]*)"\s*\)\s*$'
)
_BOOLEAN = re.compile(r'^BOOLEAN\(\s*(\w+)\s*,\s*(\w+)\s*,\s*([01])\s*,\s*"([^"]*)"\s*\)\s*$')
_CAUSALITIES = ("independent", "parameter", "input", "output")


@dataclass(frozen=True)
class Variable:
    name: str
    value_reference: int
    type: str  # "Float64" or "Boolean"
    causality: str
    start: float
    unit: str
    description: str
    min: float | None = None  # None: unbounded
    max: float | None = None

    @property
    def variability(self) -> str:
        return "fixed" if self.causality == "parameter" else "continuous"


@cache
def read_variables(path: Path = VARIABLES_FILE) -> tuple[Variable, ...]:
    """Parse the X-macro table; value references are the row order, as in the C enum."""
    variables = []
    for line_number, line in enumerate(path.read_text().splitlines(), start=1):
        text = line.strip()
        if not text.startswith(("FLOAT64(", "BOOLEAN(")):
            continue
        if match := _FLOAT64.match(text):
            name, causality, start, low, high, unit, description = match.groups()
            kind, bounds = "Float64", (_bound(low), _bound(high))
        elif match := _BOOLEAN.match(text):
            name, causality, start, description = match.groups()
            kind, unit, bounds = "Boolean", "", (None, None)
        else:
            raise ValueError(f"{path}:{line_number}: cannot read this variable declaration: {text}")
        if causality not in _CAUSALITIES:
            raise ValueError(f"{path}:{line_number}: unknown causality {causality!r} of {name}")
        if not _within(float(start), *bounds):
            raise ValueError(f"{path}:{line_number}: start {start} of {name} is outside its min and max")
        variables.append(Variable(name, len(variables), kind, causality, float(start), unit, description, *bounds))
    return tuple(variables)


def _bound(text: str) -> float | None:
    return None if text.lstrip("-") == "UNBOUNDED" else float(text)


def _within(value: float, low: float | None, high: float | None) -> bool:
    return (low is None or value >= low) and (high is None or value <= high)
