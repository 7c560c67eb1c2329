"""The scenario file's tables as typed records: each field's type, unit and bounds beside it
(msgspec.Meta), read with core.spec.SpecReader.convert and listed in docs/file_reference.md.
Checks across fields (a run at least one period long, one value per joint) stay with the code
that reads the tables (core.scenario, core.measurement)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any, Literal

from msgspec import Meta


def bounded(kind: type, ge: float | None, le: float | None, unit: str, text: str, *, gt: float | None = None) -> Any:
    """kind with its bounds, unit and description, as msgspec and the reference document read them."""
    return Annotated[kind, Meta(ge=ge, gt=gt, le=le, description=text, extra={"unit": unit})]


def text(description: str) -> Any:
    return Annotated[str, Meta(max_length=10_000, description=description)]


MASS_KG = bounded(float, 1e-6, 1e6, "kg", "a link's mass")
LENGTH_M = bounded(float, 1e-6, 1e6, "m", "a link's length")
INERTIA_KG_M2 = bounded(float, 0.0, 1e6, "kg m^2", "a link's moment of inertia about its centre of mass")
# A controller option given as a number (a gain, a rate, an initial estimate) is finite, an integer
# one (p, q) at most this large in magnitude; controller/validation checks the sign each needs.
OPTION_INT_LIMIT = 1_000_000
OPTION_SMALLEST = 1e-6  # a non-zero option smaller than this would divide by ~0


@dataclass(frozen=True)
class RunTable:
    """[scenario]"""

    duration_s: bounded(float, None, 1e6, "s", "simulated time of the run, at least one period", gt=0.0)
    period_s: bounded(float, 1e-6, 1.0, "s", "control period") = 1e-3
    name: text("the run's folder under runs/ (the file's stem by default)") = ""
    description: text("free text") = ""
    controller: text("the controller a plain `sofntsm run` uses (one of controller.registry's)") = "sofntsm"


@dataclass(frozen=True)
class HardwareTable:
    """[hardware]"""

    actuation: Annotated[Literal["immediate", "next_period"], Meta(
        description="when a torque acts: in the period it is computed, or from the next one")] = "immediate"
    torque_limit_nm: tuple[bounded(float, None, 1e6, "N m", "per joint, the drive's torque limit", gt=0.0), ...] = ()


@dataclass(frozen=True)
class TwoLinkTable:
    """[model] with type = "two_link": the controllers' nominal two-link arm."""

    type: Literal["two_link"]
    m1: MASS_KG
    m2: MASS_KG
    l1: LENGTH_M
    l2: LENGTH_M
    J1: INERTIA_KG_M2
    J2: INERTIA_KG_M2
    g: bounded(float, -1e3, 1e3, "m/s^2", "gravitational acceleration")


@dataclass(frozen=True)
class PlantStep:
    """[plant]'s generic step size (its other generic keys: q0, qdot0, load_change, disturbance)."""

    max_step_s: bounded(float, 1e-9, 1.0, "s", "largest integration step inside the FMU") = 1e-4


@dataclass(frozen=True)
class LoadChangeTable:
    """[plant.load_change]: link 2's mass changes at t_s."""

    t_s: bounded(float, 0.0, 1e6, "s", "when the load changes")
    m2: MASS_KG


@dataclass(frozen=True)
class NoiseTable:
    """[measurement.noise]: Gaussian noise, sample-and-hold."""

    type: Literal["gaussian"]
    variance: bounded(float, 0.0, 1e6, "rad^2 (q), (rad/s)^2 (qdot)", "noise variance")
    hold_s: bounded(float, 1e-9, 1e6, "s", "each drawn value is held this long")
    seed: bounded(int, 0, 2**63 - 1, "", "seed of the noise generator")
    on: Annotated[Literal["q", "qdot", "both"], Meta(description="what gets noise")] = "q"
    joints: tuple[bounded(int, 0, 1023, "", "0-based joint index"), ...] | None = None


@dataclass(frozen=True)
class QuantizerTable:
    """[measurement.quantizer]: readings rounded to their least significant bit."""

    q_lsb_rad: bounded(float, 1e-12, 1.0, "rad", "position resolution")
    qdot_lsb_rad_s: bounded(float, 1e-12, 1e3, "rad/s", "velocity resolution")
