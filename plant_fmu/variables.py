"""The FMU's variables, read from ``src/variables.def`` (the one place they are declared)."""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import cache
from pathlib import Path

SOURCE_DIR = Path(__file__).parent / "src"
VARIABLES_FILE = SOURCE_DIR / "variables.def"

_FLOAT64 = re.compile(
    r'^FLOAT64\(\s*(\w+)\s*,\s*(\w+)\s*,\s*([-+0-9.eE]+)\s*,\s*"([^"]*)"\s*,\s*"([^"]*)"\s*\)\s*$'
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
            name, causality, start, unit, description = match.groups()
            kind = "Float64"
        elif match := _BOOLEAN.match(text):
            name, causality, start, description = match.groups()
            kind, unit = "Boolean", ""
        else:
            raise ValueError(f"{path}:{line_number}: cannot read this variable declaration: {text}")
        if causality not in _CAUSALITIES:
            raise ValueError(f"{path}:{line_number}: unknown causality {causality!r} of {name}")
        variables.append(Variable(name, len(variables), kind, causality, float(start), unit, description))
    return tuple(variables)
