"""docs/file_reference.md: every key of the scenario and drive files with its type, unit, bounds and
default, read from the typed records the files are checked against (core.scenario_schema, the
controllers' options, bridge.drive_config, bridge.cia402.config), so the document and the checks
have one source. scripts/file_reference.py writes it; a test keeps it current."""

from __future__ import annotations

import dataclasses
import typing

import msgspec
from msgspec import inspect

from bridge import protocols
from bridge.drive_config import BusesEntry, BusTable
from controller.registry import CONTROLLERS
from core import scenario_schema as schema
from core.references import CSV_SHORTEST_STEP_S
from core.scenario import option_hint

SCENARIO_TABLES = (("[scenario]", schema.RunTable), ("[model] (type = \"two_link\")", schema.TwoLinkTable),
                   ("[plant] (generic keys; the others are FMU parameters by name: finite, of the type and "
                    "within the min/max the FMU declares)", schema.PlantTable),
                   ("[plant.load_change] (every other key KEY a value of the load: the FMU parameter KEY_load where "
                    "the FMU has one, else KEY; e.g. `m2` on the two-link arm, `payload_mass`, `payload_com_x` on a "
                    "URDF arm)", schema.LoadChangeTable),
                   ("[[plant.disturbance]]", schema.DisturbanceTable),
                   ("[[plant.disturbance]] `sinusoids` entries", schema.DisturbanceSinusoid),
                   ("[[reference.joints]] `terms` entry, type = \"constant\"", schema.ConstantTerm),
                   ("[[reference.joints]] `terms` entry, type = \"exponential\"", schema.ExponentialTerm),
                   ("[[reference.joints]] `terms` entry, type = \"sinusoid\"", schema.SinusoidTerm),
                   ("[[reference.joints]] `terms` entry, type = \"min_jerk\": its `segments` entries "
                    f"(each at least {schema.MIN_JERK_SHORTEST_S:g} s long)", schema.MinJerkSegmentTable),
                   ("[measurement.noise]", schema.NoiseTable),
                   ("[measurement.quantizer]", schema.QuantizerTable), ("[hardware]", schema.HardwareTable))
JOINT_NAME_DEFAULT = "`joint1`, `joint2`, ..."  # what the generic reader gives a [[joints]] entry without a name


def _drive_tables() -> list[tuple[str, type]]:
    """[bus] or [[buses]], then each protocol's tables (bridge.protocols: the application knows no protocol by name;
    one that declares no records adds none)."""
    return [("[bus]", BusTable), ("[[buses]] (instead of [bus]: an arm on several buses)", BusesEntry)] + [
        (f'{title} (protocol = "{name}")', record) for name in protocols.names()
                                    for title, record in getattr(protocols.get(name), "file_records", ())]


def _type(info: inspect.Type) -> tuple[str, str, str, str]:
    """(type, unit, bounds, description) of a field's msgspec type info."""
    unit = description = ""
    if isinstance(info, inspect.Metadata):
        unit = (info.extra or {}).get("unit", "")
        description = (info.extra_json_schema or {}).get("description", "")
        info = info.type
    if isinstance(info, inspect.VarTupleType):
        kind, unit, bounds, item_text = _type(info.item_type)
        return f"array of {kind}", unit, bounds, description or item_text
    if isinstance(info, inspect.UnionType):  # X | None: TOML has no null, so the key is optional
        kind, unit, bounds, inner_text = _type(next(t for t in info.types if not isinstance(t, inspect.NoneType)))
        return kind, unit, bounds, description or inner_text
    if isinstance(info, inspect.LiteralType):
        return "one of " + ", ".join(f"`{v!r}`".replace("'", '"') for v in info.values), unit, "", description
    kind = {inspect.IntType: "integer", inspect.FloatType: "number", inspect.StrType: "string",
            inspect.BoolType: "boolean", inspect.DataclassType: "table"}.get(type(info), type(info).__name__)
    limits = [f"{op} {_number(getattr(info, name))}" for name, op in (("ge", ">="), ("gt", ">"), ("le", "<="), ("lt", "<"))
              if getattr(info, name, None) is not None]
    if kind == "number":
        limits.insert(0, "finite")
    return kind, unit, ", ".join(limits), description


def _number(value: float) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def _table(title: str, record: type) -> list[str]:
    lines = [f"### {title}", "", "| key | type | unit | bounds | default | meaning |", "|---|---|---|---|---|---|"]
    for field in inspect.type_info(record).fields:
        kind, unit, bounds, description = _type(field.type)
        if title.startswith("[[joints]]") and field.name == "name":
            default = JOINT_NAME_DEFAULT
        elif field.required:
            default = "required"
        else:
            default = "none" if field.default is None else f"`{msgspec.json.encode(field.default).decode()}`"
        lines.append(f"| `{field.name}` | {kind} | {unit} | {bounds} | {default} | {description} |")
    return lines + [""]


def _options(name: str, options_class: type) -> list[str]:
    hints = typing.get_type_hints(options_class)
    lines = [f"### [controllers.{name}]", "", "| key | type | bounds | default |", "|---|---|---|---|"]
    for field in dataclasses.fields(options_class):
        kind, _, bounds, _ = _type(inspect.type_info(option_hint(hints[field.name])))
        if "number" in kind:
            bounds = (f"finite, within +-{schema.OPTION_FLOAT_LIMIT:g}, non-zero ones >= {schema.OPTION_SMALLEST:g} "
                      "in magnitude")
        default = msgspec.json.encode(field.default).decode() if field.default != float("inf") else "inf"
        lines.append(f"| `{field.name}` | {kind} | {bounds} | `{default}` |")
    return lines + [""]


def generate() -> str:
    lines = ["# Scenario and drive file reference", "",
             "Generated by `scripts/file_reference.py` from the records the files are checked against; do not edit.",
             "An unknown key anywhere is refused; a bad value is one line naming the file, the full key and the problem.",
             "Checks across keys (a run at least one period long, one value per joint, distinct node ids, the",
             "heartbeat time-out above its producer time, the bus load) are made after these.", "",
             "## Scenario files", ""]
    for title, record in SCENARIO_TABLES:
        lines += _table(title, record)
    lines += ["`[reference] csv = \"FILE.csv\"` instead of `joints`: a header, then rows of a time (s, within "
              f"+-{schema.REFERENCE_TIME_LIMIT_S:g}, each at least {CSV_SHORTEST_STEP_S:g} s after the one before) "
              f"and one angle per joint (rad, within +-{schema.REFERENCE_ANGLE_LIMIT_RAD:g}).", ""]
    lines += ["The controllers' options: the sign and size checks each controller adds (p and q odd with "
              "1/2 < q/p < 1, positive gains, one gain per joint) are its own (controller/*.py).", ""]
    for name, (_, options_class) in CONTROLLERS.items():
        lines += _options(name, options_class)
    lines += ["## Drive files", "", "`protocol` (string, required: one of the installed protocols, e.g. `\"cia402\"`),",
              "`description` (string), `eds` (cia402: the EDS file, relative to the drive file),",
              "`master_id` (mit: the 11-bit CAN id the drives reply on, default 0).", ""]
    for title, record in _drive_tables():
        lines += _table(title, record)
    return "\n".join(lines).rstrip() + "\n"
