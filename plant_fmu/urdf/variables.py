"""The UrdfArm FMU's variables: one table for every arm, MAX_JOINTS values of each per-joint variable
(the C model's variables.def is written from it), of which a model description shows the arm's n.

Per-joint parameters are scalars named as the two-link FMU's (q1_start, d1_amp1, ...) in FMI 2 and
3 alike, so scenarios set them the same way; the joint signals (tau, tau_ext, q, qdot, qddot, tau_d)
are FMI 2 scalars (q1..qn) or FMI 3 arrays sized by the structural parameter n_joints, each array's
value reference the one of its first element (the rest follow it inside the FMU)."""

from __future__ import annotations

import re
from dataclasses import dataclass

from ..variables import read_variables
from .urdf_reader import MAX_JOINTS

N_SINUSOIDS = 4


@dataclass(frozen=True)
class Row:
    name: str  # the C and FMI 2 name (q1, d1_amp2, g)
    value_reference: int
    type: str  # Float64 | Boolean | UInt64
    causality: str  # independent | structuralParameter | parameter | input | output
    start: float
    unit: str  # a unit, or its kind by joint type: position, velocity, acceleration, effort
    description: str
    joint: int | None = None  # 1-based, for a per-joint row
    array: str | None = None  # the FMI 3 array signal it is an element of
    array_description: str = ""  # that array's description
    min: float | None = None  # admissible values (None: unbounded); a joint's position also its URDF limits
    max: float | None = None


def _per_joint(name: str, causality: str, start: float, unit: str, description: str, array: str | None = None):
    """One spec per joint; description says "joint {j}", which an array's says as "each joint"."""
    whole = description.replace("joint {j}", "each joint") if array else ""
    return [(name.format(j=j), causality, start, unit, description.format(j=j), j, array, whole)
            for j in range(1, MAX_JOINTS + 1)]


def _rows() -> tuple[Row, ...]:
    specs = [
        ("time", "independent", 0.0, "s", "Simulation time", None, None, ""),
        ("n_joints", "structuralParameter", 0.0, "", "Number of joints of the arm (fixed by its URDF)", None, None, ""),
        ("g", "parameter", 9.81, "m/s2", "Gravitational acceleration, along world -z of the URDF", None, None, ""),
        ("max_step", "parameter", 1e-4, "s", "Largest internal RK4 step; each communication step is split into "
         "equal sub-steps no longer than this, at most 1e6 of them (a step needing more is refused)", None, None, ""),
        ("friction_velocity", "parameter", 1e-3, "velocity", "Velocity (rad/s, or m/s for a prismatic joint) of the "
         "smoothed Coulomb friction: friction * tanh(qdot / friction_velocity)", None, None, ""),
        ("load_change", "parameter", 0.0, "", "Enable the payload change", None, None, ""),
        ("t_load", "parameter", 2.0, "s", "Time the payload is picked up; the integrator splits its step exactly "
         "here", None, None, ""),
        ("payload_mass", "parameter", 0.0, "kg", "Payload mass from t_load on, a point mass at the flange", None, None, ""),
        ("payload_com_x", "parameter", 0.0, "m", "Payload position in the flange frame (the last joint's child "
         "link): x", None, None, ""),
        ("payload_com_y", "parameter", 0.0, "m", "Payload position in the flange frame: y", None, None, ""),
        ("payload_com_z", "parameter", 0.0, "m", "Payload position in the flange frame: z", None, None, ""),
    ]
    specs += _per_joint("q{j}_start", "parameter", 0.0, "position", "Initial position of joint {j}")
    specs += _per_joint("qdot{j}_start", "parameter", 0.0, "velocity", "Initial velocity of joint {j}")
    for j in range(1, MAX_JOINTS + 1):
        specs.append((f"d{j}_offset", "parameter", 0.0, "effort", f"Disturbance on joint {j}: constant offset", j, None, ""))
        for k in range(1, N_SINUSOIDS + 1):
            what = f"Disturbance on joint {j}: "
            specs += [(f"d{j}_amp{k}", "parameter", 0.0, "effort", what + f"amplitude of sinusoid {k}", j, None, ""),
                      (f"d{j}_omega{k}", "parameter", 0.0, "rad/s", what + f"angular frequency of sinusoid {k}", j, None, ""),
                      (f"d{j}_phase{k}", "parameter", 0.0, "rad", what + f"phase of sinusoid {k}", j, None, "")]
    specs += _per_joint("tau{j}", "input", 0.0, "effort", "Commanded torque (force) of joint {j}", "tau")
    specs += _per_joint("tau_ext{j}", "input", 0.0, "effort", "Additional external torque (force) on joint {j}",
                        "tau_ext")
    specs += _per_joint("q{j}", "output", 0.0, "position", "Position of joint {j}", "q")
    specs += _per_joint("qdot{j}", "output", 0.0, "velocity", "Velocity of joint {j}", "qdot")
    specs += _per_joint("qddot{j}", "output", 0.0, "acceleration",
                        "Acceleration of joint {j} (diagnostics: a drive does not report it)", "qddot")
    specs += _per_joint("tau_d{j}", "output", 0.0, "effort", "Disturbance torque (force) applied to joint {j}", "tau_d")
    specs.append(("payload_mass_actual", "output", 0.0, "kg", "Payload mass in effect (changes at t_load)", None, None, ""))
    types = {"n_joints": "UInt64", "load_change": "Boolean"}
    return tuple(Row(name, vr, types.get(name, "Float64"), causality, start, unit, description, joint, array, whole,
                     *_bounds(name, causality, joint))
                 for vr, (name, causality, start, unit, description, joint, array, whole) in enumerate(specs))


# bounds of the parameters the two-link FMU lacks; the others are the two-link FMU's (variables.def)
# of the same name, joint j's as joint 1's there
_OWN_BOUNDS = {"g": (0.0, 1e3),  # along world -z: urdf_arm.c takes no negative g
               "friction_velocity": (1e-9, 1e3), "payload_mass": (0.0, 1e6),
               **{f"payload_com_{axis}": (-1e6, 1e6) for axis in "xyz"}}


def _bounds(name: str, causality: str, joint: int | None) -> tuple[float | None, float | None]:
    if causality != "parameter" or name == "load_change":
        return None, None
    if name in _OWN_BOUNDS:
        return _OWN_BOUNDS[name]
    two_link = {v.name: v for v in read_variables()}
    as_joint_1 = re.sub(rf"^(q|qdot|d){joint}(?=_)", r"\g<1>1", name) if joint else name
    v = two_link[as_joint_1]  # a KeyError here: a new parameter needs its bounds
    return v.min, v.max


ROWS = _rows()

_MACRO = {"Float64": "FLOAT64", "Boolean": "BOOLEAN", "UInt64": "UINT64"}


def variables_def() -> str:
    """The C model's variable table (X-macros of plant_fmu/src/model.h), in value-reference order."""
    lines = ["/* Every variable of the UrdfArm FMU: written by plant_fmu/urdf/variables.py, do not edit. */"]
    for row in ROWS:
        start = repr(row.start)
        if row.type == "Float64":
            low = "-UNBOUNDED" if row.min is None else repr(row.min)
            high = "UNBOUNDED" if row.max is None else repr(row.max)
            lines.append(f'FLOAT64({row.name}, {row.causality}, {start}, {low}, {high}, "", "")')
        else:
            lines.append(f'{_MACRO[row.type]}({row.name}, {row.causality}, {int(row.start)}, "")')
    return "\n".join(lines) + "\n"
