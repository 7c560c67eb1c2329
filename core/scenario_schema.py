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
INERTIA_KG_M2 = bounded(float, 0.0, 1e6, "kg m^2", "a joint's rotor inertia, felt by that joint only (the links are point masses)")
# A controller option given as a number (a gain, a rate, an initial estimate, a torque limit in N m)
# is finite and at most OPTION_FLOAT_LIMIT in magnitude (a gain of 1e6 on an error of a radian is
# already a megatorque), an integer one (p, q) at most OPTION_INT_LIMIT; controller/validation checks
# the sign each needs.
OPTION_FLOAT_LIMIT = 1e6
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


ANGLE_LIMIT_RAD = 100.0  # |q0|: some 16 turns; anything further is a unit or sign mistake
SPEED_LIMIT_RAD_S = 1000.0  # |qdot0|
TORQUE_LIMIT_NM = 1e6  # a disturbance's offset and amplitudes, as [hardware] torque_limit_nm
DISTURBANCE_OMEGA_LIMIT_RAD_S = 1e6  # |omega|: far above any step's Nyquist rate, yet its sine stays finite


@dataclass(frozen=True)
class PlantTable:
    """[plant]'s generic keys (its tables load_change and disturbance below); any other key is an FMU
    parameter by name, checked against the FMU's declared type and min/max when the plant is configured."""

    urdf: text("the plant FMU of this URDF's arm (built on demand and cached; relative to the scenario, or one "
               "of controller/models); none: the two-link arm of eq. (22)") = ""
    max_step_s: bounded(float, 1e-9, 1.0, "s", "largest integration step inside the FMU") = 1e-4
    q0: tuple[bounded(float, -ANGLE_LIMIT_RAD, ANGLE_LIMIT_RAD, "rad", "per joint, the initial angle"), ...] | None = None
    qdot0: tuple[bounded(float, -SPEED_LIMIT_RAD_S, SPEED_LIMIT_RAD_S, "rad/s",
                         "per joint, the initial velocity"), ...] | None = None


@dataclass(frozen=True)
class DisturbanceTable:
    """[[plant.disturbance]]: a torque offset + sum_k amplitude_k sin(omega_k t + phase_k) on one joint
    (its terms in `sinusoids`, an array of [[plant.disturbance.sinusoids]] tables)."""

    joint: bounded(int, 1, 1023, "", "1-based joint index, one entry per joint at most")
    offset: bounded(float, -TORQUE_LIMIT_NM, TORQUE_LIMIT_NM, "N m", "constant torque") = 0.0


@dataclass(frozen=True)
class DisturbanceSinusoid:
    """[[plant.disturbance.sinusoids]]: one term, with exactly one of omega_rad_s and frequency_hz."""

    amplitude: bounded(float, -TORQUE_LIMIT_NM, TORQUE_LIMIT_NM, "N m", "the term's amplitude")
    omega_rad_s: bounded(float, -DISTURBANCE_OMEGA_LIMIT_RAD_S, DISTURBANCE_OMEGA_LIMIT_RAD_S, "rad/s",
                         "angular frequency") | None = None
    frequency_hz: bounded(float, -DISTURBANCE_OMEGA_LIMIT_RAD_S / 10, DISTURBANCE_OMEGA_LIMIT_RAD_S / 10, "Hz",
                          "frequency (omega = 2 pi f)") | None = None
    phase_rad: bounded(float, -1e3, 1e3, "rad", "phase") = 0.0


@dataclass(frozen=True)
class LoadChangeTable:
    """[plant.load_change]: the load changes at t_s; every other key KEY is a value of the load, the
    FMU parameter KEY_load (the value KEY takes from t_s on) where the FMU has one, else KEY, checked
    as the FMU declares it (core.plant_source.PlantSource.load_parameter)."""

    t_s: bounded(float, 0.0, 1e6, "s", "when the load changes")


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


# --- [reference] terms: q_d(t) and its first three derivatives stay finite and physical ----------
REFERENCE_ANGLE_LIMIT_RAD = 1e3  # a term's value or amplitude
REFERENCE_RATE_LIMIT = 1e4  # 1/s and rad/s: the third derivative (amplitude * rate^3) stays below 1e15
REFERENCE_TIME_LIMIT_S = 1e6  # as scenario.duration_s
MIN_JERK_SHORTEST_S = 1e-6  # a shorter move's derivatives (rise / duration^3) would overflow


def _reference_angle(text: str) -> Any:
    return bounded(float, -REFERENCE_ANGLE_LIMIT_RAD, REFERENCE_ANGLE_LIMIT_RAD, "rad", text)


@dataclass(frozen=True)
class ConstantTerm:
    """[[reference.joints]] terms entry with type = "constant": value."""

    type: Literal["constant"]
    value: _reference_angle("the constant angle")


@dataclass(frozen=True)
class ExponentialTerm:
    """type = "exponential": amplitude exp(-rate t)."""

    type: Literal["exponential"]
    amplitude: _reference_angle("the value at t = 0")
    rate: bounded(float, 0.0, REFERENCE_RATE_LIMIT, "1/s", "decay rate")


@dataclass(frozen=True)
class SinusoidTerm:
    """type = "sinusoid": amplitude sin(omega t + phase)."""

    type: Literal["sinusoid"]
    amplitude: _reference_angle("the amplitude")
    omega_rad_s: bounded(float, -REFERENCE_RATE_LIMIT, REFERENCE_RATE_LIMIT, "rad/s", "angular frequency")
    phase_rad: bounded(float, -1e3, 1e3, "rad", "phase") = 0.0


@dataclass(frozen=True)
class MinJerkSegmentTable:
    """type = "min_jerk": each of its `segments`, a rest-to-rest move at least MIN_JERK_SHORTEST_S long."""

    t_start: bounded(float, 0.0, REFERENCE_TIME_LIMIT_S, "s", "the move's start")
    t_end: bounded(float, 0.0, REFERENCE_TIME_LIMIT_S, "s", "the move's end, after t_start")
    q_start: _reference_angle("where the move starts (where the segment before ended)")
    q_end: _reference_angle("where the move ends")
