"""modelDescription.xml (and FMI 3's buildDescription.xml) of the UrdfArm FMU of one arm: the rows of
variables.py for its n joints, joint units by joint type (rad or m, N m or N)."""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

from ..model_description import BASE_UNITS, GENERATION_TOOL, LOG_CATEGORIES
from .urdf_reader import Arm
from .variables import ROWS, Row

MODEL_IDENTIFIER = "UrdfArm"  # c/model_config.h: MODEL_IDENTIFIER_STRING
DEFAULT_EXPERIMENT = 'startTime="0" stopTime="5" stepSize="0.001"'
UNITS = {**BASE_UNITS, "m/s": dict(m=1, s=-1), "N": dict(kg=1, m=1, s=-2)}
_JOINT_UNITS = {False: dict(position="rad", velocity="rad/s", acceleration="rad/s2", effort="N.m"),
                True: dict(position="m", velocity="m/s", acceleration="m/s2", effort="N")}
# outputs of the state and of time alone: no direct feedthrough from the inputs (qddot has it)
_NO_FEEDTHROUGH = {"q", "qdot", "tau_d", "payload_mass_actual"}


def _attrs(**values: object) -> str:
    return " ".join(f"{key}={quoteattr(str(value))}" for key, value in values.items() if value is not None)


def _unit(row: Row, arm: Arm, fmi_version: int) -> str:
    """A row's unit; an FMI 3 array's, or a row of no one joint's, only where all the arm's joints share it."""
    if row.unit not in _JOINT_UNITS[False]:
        return row.unit
    whole_arm = row.joint is None or (fmi_version == 3 and row.array is not None)
    joints = arm.joints if whole_arm else (arm.joints[row.joint - 1],)
    units = {_JOINT_UNITS[j.prismatic][row.unit] for j in joints}
    return units.pop() if len(units) == 1 else ""


def _visible(arm: Arm, fmi_version: int) -> list[Row]:
    """The rows a model description lists: the arm's joints only; FMI 3 arrays as their first element."""
    n = len(arm.joints)
    rows = []
    for row in ROWS:
        if row.joint is not None and row.joint > n:
            continue
        if fmi_version == 2 and row.type == "UInt64":
            continue  # the structural parameter sizes FMI 3 arrays only
        if fmi_version == 3 and row.array is not None and row.joint != 1:
            continue
        rows.append(row)
    return rows


def _start(row: Row, arm: Arm, fmi_version: int) -> str | None:
    if row.causality == "structuralParameter":
        return str(len(arm.joints))
    if row.causality not in ("parameter", "input"):
        return None
    if row.type == "Boolean":
        return "true" if row.start else "false"
    if fmi_version == 3 and row.array is not None:
        return " ".join([repr(row.start)] * len(arm.joints))
    return repr(row.start)


def _bounds(row: Row, arm: Arm) -> dict[str, str | None]:
    """min and max of a Float64 row: its own (the C setter refuses values outside them), a joint's
    start position also within the joint's URDF limits (urdf_arm.c refuses values outside those)."""
    low, high = row.min, row.max
    if row.name == f"q{row.joint}_start":
        joint = arm.joints[row.joint - 1]
        low, high = max(low, joint.lower), min(high, joint.upper)
    return dict(min=None if low is None else repr(low), max=None if high is None else repr(high))


def _name(row: Row, fmi_version: int) -> str:
    return row.array if fmi_version == 3 and row.array is not None else row.name


def _common_attrs(row: Row, arm: Arm, fmi_version: int) -> str:
    variability = "continuous" if row.causality in ("input", "output", "independent") and row.type == "Float64" else "fixed"
    return _attrs(name=_name(row, fmi_version), valueReference=row.value_reference, description=row.array_description
                  if fmi_version == 3 and row.array is not None else row.description,
                  causality=row.causality, variability=variability,
                  initial="calculated" if row.causality == "output" else None)


def _shared_sections(rows: list[Row], arm: Arm, fmi_version: int) -> str:
    names = sorted({u for r in rows if (u := _unit(r, arm, fmi_version))})
    units = "\n".join(f"    <Unit {_attrs(name=u)}>\n      <BaseUnit {_attrs(**UNITS[u])}/>\n    </Unit>" for u in names)
    categories = "\n".join(f"    <Category {_attrs(name=n, description=d)}/>" for n, d in LOG_CATEGORIES.items())
    return f"""  <UnitDefinitions>
{units}
  </UnitDefinitions>
  <LogCategories>
{categories}
  </LogCategories>
  <DefaultExperiment {DEFAULT_EXPERIMENT}/>"""


def _description(arm: Arm) -> str:
    return f"Serial arm {arm.name!r} of {len(arm.joints)} joints from its URDF, with disturbance torques and a payload change"


# model exchange: the continuous states are q and qdot, in that order; qdot is q's derivative, qddot qdot's
_DERIVATIVE_OF = {"qdot": "q", "qddot": "qdot"}


def fmi3_model_description(arm: Arm, token: str) -> str:
    rows = _visible(arm, 3)
    n_joints = next(r for r in rows if r.name == "n_joints")
    array_vr = {r.array: r.value_reference for r in rows if r.array is not None}
    elements = []
    for row in rows:
        derivative = array_vr[_DERIVATIVE_OF[row.array]] if row.array in _DERIVATIVE_OF else None
        attrs = _common_attrs(row, arm, 3) + " " + _attrs(start=_start(row, arm, 3), **_bounds(row, arm),
                                                          unit=_unit(row, arm, 3) or None, derivative=derivative)
        if row.array is not None:
            elements.append(f'    <{row.type} {attrs}>\n      <Dimension valueReference="{n_joints.value_reference}"/>'
                            f"\n    </{row.type}>")
        else:
            elements.append(f"    <{row.type} {attrs}/>")
    outputs = [r for r in rows if r.causality == "output"]
    structure = [f'    <Output valueReference="{r.value_reference}"'
                 + (' dependencies=""' if (r.array or r.name) in _NO_FEEDTHROUGH else "") + "/>" for r in outputs]
    structure += [f'    <ContinuousStateDerivative valueReference="{array_vr[name]}"/>' for name in _DERIVATIVE_OF]
    structure += [f'    <InitialUnknown valueReference="{r.value_reference}"/>' for r in outputs]
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription {_attrs(fmiVersion="3.0", modelName=arm.name, description=_description(arm),
                             generationTool=GENERATION_TOOL, instantiationToken=token,
                             variableNamingConvention="flat")}>
  <ModelExchange {_attrs(modelIdentifier=MODEL_IDENTIFIER, canGetAndSetFMUState="true",
                         canSerializeFMUState="true")}/>
  <CoSimulation {_attrs(modelIdentifier=MODEL_IDENTIFIER, canHandleVariableCommunicationStepSize="true",
                        canGetAndSetFMUState="true", canSerializeFMUState="true",
                        providesIntermediateUpdate="false", hasEventMode="false")}/>
{_shared_sections(rows, arm, 3)}
  <ModelVariables>
{chr(10).join(elements)}
  </ModelVariables>
  <ModelStructure>
{chr(10).join(structure)}
  </ModelStructure>
</fmiModelDescription>
"""


def fmi2_model_description(arm: Arm, token: str, source_files: list[str]) -> str:
    rows = _visible(arm, 2)
    elements = []
    for row in rows:
        element = "Real" if row.type == "Float64" else "Boolean"
        type_attrs = _attrs(start=_start(row, arm, 2), **_bounds(row, arm),
                            unit=_unit(row, arm, 2) or None)
        elements.append(f"    <ScalarVariable {_common_attrs(row, arm, 2)}>\n      <{element} {type_attrs}/>\n"
                        "    </ScalarVariable>")
    index = {r.name: i for i, r in enumerate(rows, start=1)}  # FMI 2 refers to variables by 1-based index
    outputs = [r for r in rows if r.causality == "output"]
    output_rows = "\n".join(f'      <Unknown index="{index[r.name]}"'
                            + (' dependencies=""' if (r.array or r.name) in _NO_FEEDTHROUGH else "") + "/>"
                            for r in outputs)
    initial_rows = "\n".join(f'      <Unknown index="{index[r.name]}"/>' for r in outputs)
    files = "\n".join(f'      <File name="{name}"/>' for name in source_files)
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription {_attrs(fmiVersion="2.0", modelName=arm.name, description=_description(arm),
                             generationTool=GENERATION_TOOL, guid=token, variableNamingConvention="flat",
                             numberOfEventIndicators=0)}>
  <CoSimulation {_attrs(modelIdentifier=MODEL_IDENTIFIER, canHandleVariableCommunicationStepSize="true",
                        canGetAndSetFMUstate="true", canSerializeFMUstate="true",
                        canNotUseMemoryManagementFunctions="true")}>
    <SourceFiles>
{files}
    </SourceFiles>
  </CoSimulation>
{_shared_sections(rows, arm, 2)}
  <ModelVariables>
{chr(10).join(elements)}
  </ModelVariables>
  <ModelStructure>
    <Outputs>
{output_rows}
    </Outputs>
    <InitialUnknowns>
{initial_rows}
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""
