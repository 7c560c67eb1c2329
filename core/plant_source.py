"""Which plant FMU a scenario runs against: the two-link arm's (the default) or the UrdfArm FMU of the
URDF `[plant] urdf` names. Its parameter names are known before it is built (from the FMU's variable
table), so a scenario is checked without building anything; the FMU itself is built on demand and
cached (plant_fmu.build, plant_fmu.urdf.build: rebuilt only when what goes into it changed)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

from plant_fmu.plant import PlantFmu

LOAD_VALUE_SUFFIX = "_load"  # an FMU parameter KEY_load: the value KEY takes from the load change on


@dataclass(frozen=True)
class PlantSource:
    urdf: Path | None = None  # the true arm's URDF; None: the two-link arm of eq. (22)

    @cached_property
    def parameter_names(self) -> frozenset[str]:
        if self.urdf is None:
            from plant_fmu.variables import read_variables

            return frozenset(v.name for v in read_variables() if v.causality == "parameter")
        from plant_fmu.urdf.variables import ROWS

        return frozenset(row.name for row in ROWS if row.causality == "parameter")

    def load_parameter(self, key: str) -> str | None:
        """The FMU parameter a [plant.load_change] key sets: KEY_load, the value KEY takes at the load
        change, where the FMU has one (the two-link arm's m2 -> m2_load); else KEY itself, a parameter
        of the load alone (a URDF arm's payload_mass, payload_com_x); None if the FMU has neither."""
        for name in (key + LOAD_VALUE_SUFFIX, key):
            if name in self.parameter_names:
                return name
        return None

    def fmu_path(self, fmi_version: int = 3) -> Path:
        """The FMU, built now unless the cached one is up to date."""
        if self.urdf is None:
            from plant_fmu.build import build_fmu

            return build_fmu(fmi_version)
        from plant_fmu.urdf.build import build_urdf_fmu

        return build_urdf_fmu(self.urdf, fmi_version)

    def open(self) -> PlantFmu:
        """A PlantFmu of this plant (the caller closes it)."""
        return PlantFmu(self.fmu_path())
