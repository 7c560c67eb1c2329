"""Scenario files (TOML): what a run is made of, read and checked before anything runs.

Every problem is reported as one ScenarioError naming the file, the key and the problem. A scenario
may start from another with `include = "base.toml"`: the base is read (and checked) first, then this
file's tables are merged over it key by key (arrays and values replace, tables merge).

The joint count is the [model]'s. What only the plant FMU can tell (its parameter names, how many
sinusoid terms it offers, its joint count) is checked when the plant is configured
(core.plant_setup), with the same kind of error."""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import re
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, get_args, get_origin

import numpy as np

import controller
from controller.model import RobotModel
from controller.registry import CONTROLLERS
from controller.two_link import TwoLinkArm
from core.measurement import MeasurementStage, measurement_from_spec
from core.plant_source import LOAD_VALUE_SUFFIX, PlantSource
from core.references import Reference, ReferenceCsvError, reference_from_spec
from core.scenario_schema import (OPTION_FLOAT_LIMIT, OPTION_INT_LIMIT, OPTION_SMALLEST, DisturbanceSinusoid,
                                  DisturbanceTable, HardwareTable, LoadChangeTable, PlantTable, RunTable, TwoLinkTable,
                                  bounded)
from core.spec import InputFileError, SpecError, SpecReader, read_toml

MAX_INCLUDE_DEPTH = 32
TOP_LEVEL_KEYS = ("include", "scenario", "plant", "model", "reference", "measurement", "controllers", "hardware")


class ScenarioError(InputFileError):
    """A scenario file that cannot be run: file, key and problem, on one line."""


@dataclass(frozen=True)
class Scenario:
    path: Path
    name: str
    description: str
    duration_s: float
    period_s: float
    controller: str  # the controller a plain `sofntsm run` uses
    plant_parameters: dict[str, float | bool]  # by FMU variable name
    plant_keys: dict[str, str]  # FMU variable name -> the scenario key it comes from, for errors
    model: RobotModel  # the controllers' nominal model; its joint count is the scenario's
    reference: Reference
    measurement_spec: dict[str, Any]
    controller_options: dict[str, Any]  # options dataclass per controller name
    actuation: str
    torque_limit_nm: tuple[float, ...]  # per joint, () for none
    plant: PlantSource = PlantSource()  # the plant FMU: the two-link arm's, or a URDF arm's ([plant] urdf)

    @property
    def n_joints(self) -> int:
        return self.model.n_joints

    @property
    def n_steps(self) -> int:
        return round(self.duration_s / self.period_s)

    def measurement(self) -> MeasurementStage:
        """A fresh measurement stage (its noise generator starts from the seed)."""
        return measurement_from_spec(self.measurement_spec, self.n_joints)

    def with_duration(self, duration_s: float) -> "Scenario":
        if not (math.isfinite(duration_s) and duration_s > 0):
            raise ScenarioError(self.path, "scenario.duration_s", f"must be > 0, got {duration_s}")
        return dataclasses.replace(self, duration_s=duration_s)


def _merge(base: dict, override: dict) -> dict:
    merged = dict(base)
    for key, value in override.items():
        merged[key] = _merge(merged[key], value) if isinstance(value, dict) and isinstance(merged.get(key), dict) else value
    return merged


def _include_chain(path: Path) -> list[tuple[Path, dict]]:
    """This file and the files it includes, base last, each read once: [(path, tables)]."""
    chain = [(path, read_toml(path, ScenarioError))]
    while (include := chain[-1][1].pop("include", None)) is not None:
        includer = chain[-1][0]
        if not isinstance(include, str) or not include.strip():
            raise ScenarioError(includer, "include", "expected the path of a scenario file (a non-empty string)")
        base = Path(os.path.realpath(includer.parent / include))  # realpath: a symlink loop does not raise
        seen = [Path(os.path.realpath(file)) for file, _ in chain]
        if base in seen:
            cycle = " -> ".join(map(str, seen[seen.index(base):] + [base]))
            raise ScenarioError(includer, "include", f"include cycle: {cycle}")
        if len(chain) > MAX_INCLUDE_DEPTH:
            raise ScenarioError(includer, "include", f"more than {MAX_INCLUDE_DEPTH} levels of include")
        try:
            chain.append((base, read_toml(base, ScenarioError)))
        except ScenarioError as error:  # the base cannot be read: the include names it
            raise ScenarioError(includer, "include", f"{include}: {error.problem}") from None
    for file, tables in chain:
        _anchor_urdfs(file, tables)
    return chain


def _anchor_urdfs(file: Path, tables: dict) -> None:
    """A URDF a file names relative to itself as an absolute path: a file including it (a study's
    point, another scenario) may sit elsewhere. A name found nowhere stays as given (and is looked up
    in controller/models, or refused, when the scenario is built)."""
    for table in (tables.get("plant"), tables.get("model")):
        name = table.get("urdf") if isinstance(table, dict) else None
        if isinstance(name, str) and name and (file.parent / name).is_file():
            table["urdf"] = str((file.parent / name).resolve())


def scenario_tables(path: str | Path) -> dict:
    """A scenario file's tables with its includes merged (tables key by key, arrays and values
    replaced), as load_scenario reads them."""
    data: dict = {}
    for _, tables in reversed(_include_chain(Path(path))):
        data = _merge(data, tables)
    return data


def load_scenario(path: str | Path) -> Scenario:
    """The scenario of a file. Each base it includes must stand on its own, its errors naming its own
    file, so the chain is built from the base up, every file read once."""
    data: dict = {}
    for file, tables in reversed(_include_chain(Path(path))):
        data = _merge(data, tables)
        try:
            scenario = _build(file, data)
        except SpecError as error:
            raise ScenarioError(file, error.key, error.message) from None
        except ReferenceCsvError as error:
            raise ScenarioError(file, "reference.csv", str(error)) from None
    return scenario


def _build(path: Path, data: dict) -> Scenario:
    root = SpecReader(data, "")
    root.allow_keys(*TOP_LEVEL_KEYS)

    def table(name: str, required: bool = True) -> SpecReader:
        return root.table(name) if required or root.has(name) else SpecReader({}, name)

    run_table = table("scenario")
    run = run_table.convert(RunTable)
    period_s, duration_s = run.period_s, run.duration_s
    if duration_s < period_s:
        raise SpecError("scenario.duration_s", f"is shorter than one period ({period_s} s)")
    controller = SpecReader({"controller": run.controller}, "scenario").string("controller", choices=tuple(CONTROLLERS))

    model = _model(table("model"), path)
    n_joints = model.n_joints
    plant_table = table("plant")
    plant = _plant_source(plant_table, path, n_joints)
    plant_parameters, plant_keys = _plant_parameters(plant_table, data["plant"], n_joints, plant)
    reference = reference_from_spec(data.get("reference", {}), model.n_joints, base_dir=path.parent)
    measurement_spec = data.get("measurement", {})
    measurement_from_spec(measurement_spec, n_joints)  # checked now, built fresh per run

    hardware = table("hardware", required=False).convert(HardwareTable)
    actuation, torque_limit = hardware.actuation, hardware.torque_limit_nm
    if torque_limit and len(torque_limit) != n_joints:
        raise SpecError("hardware.torque_limit_nm", f"expected {n_joints} values (one per joint), got {len(torque_limit)}")

    options_tables = table("controllers", required=False)
    options_tables.allow_keys(*CONTROLLERS)
    controller_options = {}
    for name, (controller_class, options_class) in CONTROLLERS.items():
        spec = options_tables.table(name) if options_tables.has(name) else SpecReader({}, f"controllers.{name}")
        options = controller_options[name] = options_from_table(options_class, spec)
        try:  # sizes of per-joint gains are checked against the model by the constructor
            controller_class(model, reference, options, period_s=period_s)
        except ValueError as error:
            raise option_error(spec.key, typing.get_type_hints(options_class), error) from None

    name = _folder_name(run.name if run_table.has("name") else path.stem)
    return Scenario(path=path, name=name, description=run.description,
                    duration_s=duration_s, period_s=period_s, controller=controller,
                    plant_parameters=plant_parameters, plant_keys=plant_keys, model=model, reference=reference,
                    measurement_spec=measurement_spec, controller_options=controller_options,
                    actuation=actuation, torque_limit_nm=torque_limit, plant=plant)


def _folder_name(name: str) -> str:
    """scenario.name names the run's folder (runs/NAME/...): one plain folder name, nothing that
    would lead outside runs/."""
    if (not name or name in (".", "..") or any(c in name for c in "/\\")
            or any(ord(c) < 32 or ord(c) == 127 for c in name)):
        raise SpecError("scenario.name", f"{name!r}: must be a plain folder name (not empty, not . or .., "
                                         "no / or \\, no control characters)")
    return name


GENERIC_PLANT_KEYS = ("urdf", "q0", "qdot0", "max_step_s", "load_change", "disturbance")


def _plant_source(plant: SpecReader, path: Path, n_joints: int) -> PlantSource:
    """The two-link arm's FMU, or the one of the URDF [plant] urdf names (read now: a URDF that is no
    serial arm of the model's joint count is refused before anything is built)."""
    name = plant.part("urdf").convert(PlantTable).urdf
    if not name:
        return PlantSource()
    key = f"{plant.key}.urdf"
    urdf = _find_urdf(name, path, key)
    from plant_fmu.urdf.urdf_reader import UrdfError, read_urdf

    try:
        joints = len(read_urdf(urdf).joints)
    except UrdfError as error:
        raise SpecError(key, str(error)) from None
    if joints != n_joints:
        raise SpecError(key, f"{urdf}: has {joints} joints, the scenario's model {n_joints}")
    return PlantSource(urdf.resolve())


def _plant_parameters(plant: SpecReader, table: dict, n_joints: int,
                      source: PlantSource) -> tuple[dict[str, float | bool], dict[str, str]]:
    """The [plant] table as FMU parameters, with the scenario key of each. Keys other than the
    generic ones are FMU parameters by name; names (and the values) are the FMU's to check, when
    the plant is configured (core.plant_setup). The load change's values are the FMU's by
    PlantSource.load_parameter."""
    values: dict[str, float | bool] = {}
    keys: dict[str, str] = {}

    def put(fmu_name: str, value: float | bool, key: str) -> None:
        values[fmu_name], keys[fmu_name] = value, key

    for name, raw in table.items():
        if name not in GENERIC_PLANT_KEYS:
            value = plant.boolean(name) if isinstance(raw, bool) else plant.number(name)
            put(name, value, f"{plant.key}.{name}")
    generic = plant.part("max_step_s", "q0", "qdot0").convert(PlantTable)
    for name, fmu_name in (("q0", "q{}_start"), ("qdot0", "qdot{}_start")):
        given = getattr(generic, name)
        if given is not None:
            if len(given) != n_joints:
                raise SpecError(f"{plant.key}.{name}", f"expected {n_joints} values (one per joint), got {len(given)}")
            for j, value in enumerate(given, start=1):
                put(fmu_name.format(j), value, f"{plant.key}.{name}")
    put("max_step", generic.max_step_s, f"{plant.key}.max_step_s")

    put("load_change", plant.has("load_change"), f"{plant.key}.load_change")
    if plant.has("load_change"):
        load_table = plant.table("load_change")
        put("t_load", load_table.part("t_s").convert(LoadChangeTable).t_s, f"{load_table.key}.t_s")
        for name in table["load_change"]:
            if name == "t_s":
                continue
            fmu_name = source.load_parameter(name)
            if fmu_name is None:
                raise SpecError(f"{load_table.key}.{name}", f"unknown key: the plant FMU has neither "
                                                            f"{name}{LOAD_VALUE_SUFFIX} (the value of {name} from t_s "
                                                            f"on) nor a parameter {name}")
            put(fmu_name, load_table.number(name), f"{load_table.key}.{name}")

    if plant.has("disturbance"):
        seen = set()
        for entry in plant.tables("disturbance"):
            entry.allow_keys("joint", "offset", "sinusoids")
            disturbance = entry.part("joint", "offset").convert(DisturbanceTable)
            joint = disturbance.joint
            if not 1 <= joint <= n_joints:
                raise SpecError(f"{entry.key}.joint", f"must be 1..{n_joints}, got {joint}")
            if joint in seen:
                raise SpecError(f"{entry.key}.joint", f"joint {joint} has a disturbance already")
            seen.add(joint)
            put(f"d{joint}_offset", disturbance.offset, f"{entry.key}.offset")
            sinusoids = entry.tables("sinusoids") if entry.has("sinusoids") else []
            for k, term_table in enumerate(sinusoids, start=1):
                term = term_table.convert(DisturbanceSinusoid)
                if (term.omega_rad_s is None) == (term.frequency_hz is None):
                    raise SpecError(term_table.key, "give exactly one of omega_rad_s or frequency_hz")
                omega = term.omega_rad_s if term.omega_rad_s is not None else 2 * math.pi * term.frequency_hz
                put(f"d{joint}_amp{k}", term.amplitude, f"{term_table.key}.amplitude")
                omega_key = "omega_rad_s" if term.omega_rad_s is not None else "frequency_hz"
                put(f"d{joint}_omega{k}", omega, f"{term_table.key}.{omega_key}")
                put(f"d{joint}_phase{k}", term.phase_rad, f"{term_table.key}.phase_rad")
    return values, keys


MODELS_DIR = Path(controller.__file__).parent / "models"  # URDFs shipped with the project


def _model(model: SpecReader, path: Path) -> RobotModel:
    kind = model.string("type", choices=("two_link", "urdf"))
    if kind == "two_link":
        arm = model.convert(TwoLinkTable)
        return TwoLinkArm(m1=arm.m1, m2=arm.m2, l1=arm.l1, l2=arm.l2, J1=arm.J1, J2=arm.J2, g=arm.g)
    model.allow_keys("type", "urdf")
    return _urdf_model(model.string("urdf"), path, f"{model.key}.urdf")


def _find_urdf(name: str, path: Path, key: str) -> Path:
    """The URDF relative to the scenario file, or (a bare name) one of controller/models."""
    candidates = [path.parent / name]
    if Path(name).name == name:
        candidates += [MODELS_DIR / name, MODELS_DIR / f"{name}.urdf"]
    urdf = next((c for c in candidates if c.is_file()), None)
    if urdf is None:
        raise SpecError(key, "no such file: " + " nor ".join(str(c) for c in candidates))
    return urdf


def _urdf_model(name: str, path: Path, key: str) -> RobotModel:
    urdf = _find_urdf(name, path, key)
    from controller.urdf_model import UrdfModel  # Pinocchio only when a scenario asks for it

    try:
        return UrdfModel(urdf)
    except ImportError:
        raise SpecError(key, "a URDF model needs Pinocchio: install the urdf extra "
                             "(pip install 'sofntsm-hil[urdf]')") from None
    except (ValueError, RuntimeError) as error:
        raise SpecError(key, f"{urdf}: {str(error).strip().splitlines()[0]}") from None


def options_from_table(options_class: type, spec: SpecReader) -> Any:
    """An options dataclass from a TOML table: each given key read by the field's type hint, a number
    finite within +-OPTION_FLOAT_LIMIT (an integer within +-OPTION_INT_LIMIT), a non-zero one no smaller
    than OPTION_SMALLEST in magnitude (a gain of 1e-300 would divide by ~0); the dataclass's own checks
    (p, q, signs, ...) are reported against the key their message names."""
    fields = {f.name: f for f in dataclasses.fields(options_class) if f.init}
    spec.allow_keys(*fields)
    given = tuple(name for name in fields if spec.has(name))
    read = spec.convert(_options_record(options_class, given))
    values = {name: getattr(read, name) for name in given}
    for name, value in values.items():
        for i, number in enumerate(value if isinstance(value, tuple) else (value,)):
            index = f"[{i}]" if isinstance(value, tuple) else ""
            if isinstance(number, float) and 0 < abs(number) < OPTION_SMALLEST:
                raise SpecError(f"{spec.key}.{name}{index}",
                                f"must be 0 or at least {OPTION_SMALLEST} in magnitude, got {number!r}")
    try:
        return options_class(**values)
    except ValueError as error:
        raise option_error(spec.key, fields, error) from None


@functools.cache
def _options_record(options_class: type, given: tuple[str, ...]) -> type:
    """The record of the given options, as msgspec reads them (made once: making a dataclass costs ~1 ms)."""
    hints = typing.get_type_hints(options_class)
    return dataclasses.make_dataclass(f"{options_class.__name__}Table",
                                      [(name, option_hint(hints[name])) for name in given], frozen=True)


def option_hint(hint: Any) -> Any:
    """The type a TOML value of an option must have, with the bounds of a number."""
    if hint is int:
        return bounded(int, -OPTION_INT_LIMIT, OPTION_INT_LIMIT, "", "a controller option")
    if hint is float:
        return bounded(float, -OPTION_FLOAT_LIMIT, OPTION_FLOAT_LIMIT, "", "a controller option")
    if get_origin(hint) is tuple:
        return tuple[option_hint(get_args(hint)[0]), ...]
    if hint in (bool, str) or get_origin(hint) is Literal:
        return hint
    raise TypeError(f"unsupported option type {hint}")


def option_error(key: str, fields: Any, error: ValueError) -> SpecError:
    """A controller's or its options' ValueError on the key its message starts with ("k1 has 3 entries")."""
    first = re.match(r"\w+", str(error))
    name = first[0] if first and first[0] in fields else ""
    return SpecError(f"{key}.{name}" if name else key, str(error))
