"""modelDescription.xml (and FMI 3's buildDescription.xml) for the TwoLinkArm FMU, written from
variables.def, so the XML and the C variable table cannot drift apart."""

from __future__ import annotations

import hashlib
import uuid

from .variables import Variable, read_variables

MODEL_IDENTIFIER = "TwoLinkArm"
DESCRIPTION = "Two-link planar arm of Yi & Zhai (2019), eq. (22), with disturbance torques and a load change"
GENERATION_TOOL = "sofntsm-hil"
LOG_CATEGORIES = {"logEvents": "Time events (the load change)", "logStatusError": "Calls that return an error"}
DEFAULT_EXPERIMENT = 'startTime="0" stopTime="5" stepSize="0.001"'


def instantiation_token(sources: dict[str, bytes]) -> str:
    """A GUID tied to the sources, so a binary built from other sources is refused at instantiation."""
    digest = hashlib.sha256(b"".join(name.encode() + content for name, content in sorted(sources.items())))
    return "{" + str(uuid.UUID(bytes=digest.digest()[:16])) + "}"


# xml.sax.saxutils.quoteattr's escapes, here because importing xml.sax.saxutils pulls in urllib,
# http and ssl (some 15 ms in every run that checks the FMU is up to date)
_ATTRIBUTE_ESCAPES = str.maketrans({"&": "&amp;", "<": "&lt;", ">": "&gt;", "\n": "&#10;", "\r": "&#13;", "\t": "&#9;"})


def quoteattr(text: str) -> str:
    """text as a quoted XML attribute value, as xml.sax.saxutils.quoteattr gives it: in double quotes,
    or single ones if it holds a double quote but no single one, else with &quot;."""
    text = text.translate(_ATTRIBUTE_ESCAPES)
    if '"' not in text:
        return f'"{text}"'
    if "'" not in text:
        return f"'{text}'"
    return '"' + text.replace('"', "&quot;") + '"'


def _attrs(**values: object) -> str:
    return " ".join(f"{key}={quoteattr(str(value))}" for key, value in values.items() if value is not None)


# Each unit of variables.def as a product of SI base units (exponents; factor 1, offset 0), so that
# importers can check and convert units rather than compare their names.
BASE_UNITS = {
    "s": dict(s=1), "kg": dict(kg=1), "m": dict(m=1), "kg.m2": dict(kg=1, m=2), "m/s2": dict(m=1, s=-2),
    "rad": dict(rad=1), "rad/s": dict(rad=1, s=-1), "rad/s2": dict(rad=1, s=-2), "N.m": dict(kg=1, m=2, s=-2),
}


def _units(variables: tuple[Variable, ...]) -> str:
    rows = []
    for name in sorted({v.unit for v in variables if v.unit}):
        if name not in BASE_UNITS:
            user = next(v.name for v in variables if v.unit == name)
            raise ValueError(f"variables.def: unit {name!r} of {user} has no SI base unit in "
                             "model_description.BASE_UNITS")
        rows.append(f"    <Unit {_attrs(name=name)}>\n      <BaseUnit {_attrs(**BASE_UNITS[name])}/>\n    </Unit>")
    return "\n".join(rows)


def _log_categories() -> str:
    return "\n".join(f"    <Category {_attrs(name=n, description=d)}/>" for n, d in LOG_CATEGORIES.items())


def _shared_sections(variables: tuple[Variable, ...]) -> str:
    """The elements FMI 2.0 and 3.0 write alike, between the interface type and ModelVariables."""
    return f"""  <UnitDefinitions>
{_units(variables)}
  </UnitDefinitions>
  <LogCategories>
{_log_categories()}
  </LogCategories>
  <DefaultExperiment {DEFAULT_EXPERIMENT}/>"""


def _variable_attrs(v: Variable) -> str:
    """The attributes FMI 2.0 (ScalarVariable) and 3.0 (Float64, Boolean) give a variable alike."""
    return _attrs(name=v.name, valueReference=v.value_reference, description=v.description,
                  causality=v.causality, variability=v.variability if v.type == "Float64" else "fixed",
                  initial="calculated" if v.causality == "output" else None)


def _bounds(v: Variable) -> dict[str, str | None]:
    """min and max of a Float64 (FMI 3) or Real (FMI 2): the C setter refuses values outside them."""
    return dict(min=None if v.min is None else repr(v.min), max=None if v.max is None else repr(v.max))


def _start(v: Variable) -> str | None:
    if v.causality not in ("parameter", "input"):
        return None
    if v.type == "Boolean":
        return "true" if v.start else "false"
    return repr(v.start)


# Outputs of the state (q, qdot) and of time alone (tau_d, m2_actual) have no direct feedthrough from
# the inputs; the accelerations do (dependencies left unstated: "depends on all").
_NO_FEEDTHROUGH = {"q1", "q2", "qdot1", "qdot2", "tau_d1", "tau_d2", "m2_actual"}
# model exchange: the continuous states are q1, q2, qdot1, qdot2 (two_link_arm.c's order), and their
# derivatives these outputs, in that order
_DERIVATIVE_OF = {"qdot1": "q1", "qdot2": "q2", "qddot1": "qdot1", "qddot2": "qdot2"}


def fmi3_model_description(token: str) -> str:
    variables = read_variables()
    vr = {v.name: v.value_reference for v in variables}
    rows = []
    for v in variables:
        derivative = vr[_DERIVATIVE_OF[v.name]] if v.name in _DERIVATIVE_OF else None
        attrs = _variable_attrs(v) + " " + _attrs(start=_start(v), **_bounds(v), unit=v.unit or None,
                                                  derivative=derivative)
        rows.append(f"    <{v.type} {attrs}/>")
    outputs = [v for v in variables if v.causality == "output"]
    structure = [
        f'    <Output valueReference="{v.value_reference}"'
        + (' dependencies=""' if v.name in _NO_FEEDTHROUGH else "")
        + "/>"
        for v in outputs
    ]
    structure += [f'    <ContinuousStateDerivative valueReference="{vr[name]}"/>' for name in _DERIVATIVE_OF]
    structure += [f'    <InitialUnknown valueReference="{v.value_reference}"/>' for v in outputs]
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription {_attrs(fmiVersion="3.0", modelName=MODEL_IDENTIFIER, description=DESCRIPTION,
                             generationTool=GENERATION_TOOL, instantiationToken=token,
                             variableNamingConvention="flat")}>
  <ModelExchange {_attrs(modelIdentifier=MODEL_IDENTIFIER, canGetAndSetFMUState="true",
                         canSerializeFMUState="true")}/>
  <CoSimulation {_attrs(modelIdentifier=MODEL_IDENTIFIER, canHandleVariableCommunicationStepSize="true",
                        canGetAndSetFMUState="true", canSerializeFMUState="true",
                        providesIntermediateUpdate="false", hasEventMode="false")}/>
{_shared_sections(variables)}
  <ModelVariables>
{chr(10).join(rows)}
  </ModelVariables>
  <ModelStructure>
{chr(10).join(structure)}
  </ModelStructure>
</fmiModelDescription>
"""


def fmi3_build_description(source_files: list[str], libraries: list[str],
                           model_identifier: str = MODEL_IDENTIFIER) -> str:
    files = "\n".join(f'      <SourceFile name="{name}"/>' for name in source_files)
    # external: the libraries come with the platform, not in the FMU's sources
    links = "".join(f'\n    <Library name="{name}" external="true"/>' for name in libraries)
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiBuildDescription fmiVersion="3.0">
  <BuildConfiguration modelIdentifier="{model_identifier}">
    <SourceFileSet language="C11">
{files}
    </SourceFileSet>{links}
  </BuildConfiguration>
</fmiBuildDescription>
"""


def fmi2_model_description(token: str, source_files: list[str]) -> str:
    """canNotUseMemoryManagementFunctions: the FMU allocates with malloc, never with the importer's
    allocateMemory callback."""
    variables = read_variables()
    rows = []
    for v in variables:
        attrs = _variable_attrs(v)
        type_attrs = _attrs(start=_start(v), **_bounds(v), unit=v.unit or None)
        element = "Real" if v.type == "Float64" else "Boolean"
        rows.append(f"    <ScalarVariable {attrs}>\n      <{element} {type_attrs}/>\n    </ScalarVariable>")
    # FMI 2 refers to variables by their 1-based index in ModelVariables
    index = {v.name: i for i, v in enumerate(variables, start=1)}
    outputs = [v for v in variables if v.causality == "output"]
    output_rows = "\n".join(
        f'      <Unknown index="{index[v.name]}"' + (' dependencies=""' if v.name in _NO_FEEDTHROUGH else "") + "/>"
        for v in outputs
    )
    initial_rows = "\n".join(f'      <Unknown index="{index[v.name]}"/>' for v in outputs)
    files = "\n".join(f'      <File name="{name}"/>' for name in source_files)
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription {_attrs(fmiVersion="2.0", modelName=MODEL_IDENTIFIER, description=DESCRIPTION,
                             generationTool=GENERATION_TOOL, guid=token, variableNamingConvention="flat",
                             numberOfEventIndicators=0)}>
  <CoSimulation {_attrs(modelIdentifier=MODEL_IDENTIFIER, canHandleVariableCommunicationStepSize="true",
                        canGetAndSetFMUstate="true", canSerializeFMUstate="true",
                        canNotUseMemoryManagementFunctions="true")}>
    <SourceFiles>
{files}
    </SourceFiles>
  </CoSimulation>
{_shared_sections(variables)}
  <ModelVariables>
{chr(10).join(rows)}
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
