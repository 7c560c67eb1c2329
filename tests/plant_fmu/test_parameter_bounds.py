"""The two-link FMU's parameters declare their min, max and unit in modelDescription.xml (FMI 3 and 2),
the bounds the scenario file keeps for the same quantities (core/scenario_schema.py), and the FMU
itself refuses a value outside them, naming the variable and the bound, for a host that ignores the
declaration (FMPy sets start values without looking at min and max)."""

from typing import get_args, get_type_hints

import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException

from core import scenario_schema as schema
from plant_fmu.build import build_fmu
from plant_fmu.plant import PlantFmu, PlantParameterError

NO_MIN = {"max_step"}  # > 0, and the sub-step limit per communication step: no fixed min (variables.def)


def declared(path) -> dict:
    return {v.name: v for v in read_model_description(path).modelVariables if v.causality == "parameter"}


def test_every_parameter_declares_min_max_and_unit(any_fmu):
    _, path = any_fmu
    for name, v in declared(path).items():
        if v.type == "Boolean":
            continue
        assert v.unit, name
        assert v.max is not None and (v.min is not None) != (name in NO_MIN), name
        assert (v.min is None or float(v.min) <= float(v.start)) and float(v.start) <= float(v.max), name


def _schema_bounds(table, field: str) -> tuple[float, float]:
    """(ge, le) of a field of a scenario table (of its number where it may be absent)."""
    hint = get_type_hints(table, include_extras=True)[field]
    if not hasattr(hint, "__metadata__"):  # bounded(...) | None
        hint = next(arg for arg in get_args(hint) if hasattr(arg, "__metadata__"))
    meta = hint.__metadata__[0]
    return meta.ge, meta.le


def test_the_bounds_are_the_scenario_files_for_the_same_quantities(fmu3):
    expected = {name: _schema_bounds(schema.TwoLinkTable, name) for name in ("m1", "m2", "l1", "l2", "J1", "J2", "g")}
    expected["m2_load"] = _schema_bounds(schema.TwoLinkTable, "m2")  # a load change's values are the FMU's to bound: a mass
    expected["t_load"] = _schema_bounds(schema.LoadChangeTable, "t_s")
    for j in (1, 2):
        expected[f"q{j}_start"] = (-schema.ANGLE_LIMIT_RAD, schema.ANGLE_LIMIT_RAD)
        expected[f"qdot{j}_start"] = (-schema.SPEED_LIMIT_RAD_S, schema.SPEED_LIMIT_RAD_S)
        expected[f"d{j}_offset"] = _schema_bounds(schema.DisturbanceTable, "offset")
        for k in range(1, 5):
            expected[f"d{j}_amp{k}"] = _schema_bounds(schema.DisturbanceSinusoid, "amplitude")
            expected[f"d{j}_omega{k}"] = _schema_bounds(schema.DisturbanceSinusoid, "omega_rad_s")
            expected[f"d{j}_phase{k}"] = _schema_bounds(schema.DisturbanceSinusoid, "phase_rad")
    variables = declared(fmu3)
    assert {name: (float(variables[name].min), float(variables[name].max)) for name in expected} == expected
    assert float(variables["max_step"].max) == _schema_bounds(schema.PlantTable, "max_step_s")[1]


OUT_OF_RANGE = [("m1", 1e7, "m1 must be <= 1e+06 (its declared max), got 1e+07"),
                ("l2", 1e-9, "l2 must be >= 1e-06 (its declared min), got 1e-09"),
                ("g", -2e3, "g must be >= -1000 (its declared min), got -2000"),
                ("qdot2_start", 1e4, "qdot2_start must be <= 1000 (its declared max), got 10000"),
                ("d1_phase3", 1e4, "d1_phase3 must be <= 1000 (its declared max), got 10000"),
                ("t_load", -1.0, "t_load must be >= 0 (its declared min), got -1"),
                ("max_step", 2.0, "max_step must be <= 1 (its declared max), got 2")]


# the FMI versions and interfaces the two-link FMU offers
INTERFACES = [(3, "CoSimulation"), (3, "ModelExchange"), (2, "CoSimulation")]


@pytest.mark.parametrize("version, fmi_type", INTERFACES, ids=[f"fmi{v}-{kind}" for v, kind in INTERFACES])
@pytest.mark.parametrize("name, value, message", OUT_OF_RANGE, ids=[case[0] for case in OUT_OF_RANGE])
def test_fmpy_setting_a_value_out_of_range_is_an_error_naming_the_variable_and_bound(version, fmi_type, name,
                                                                                    value, message, tmp_path):
    messages = []
    with pytest.raises(FMICallException, match="Set(Float64|Real) failed"):
        # an unzipped folder of the test's own: simulate_fmu leaves its temporary one behind when it raises
        simulate_fmu(extract(build_fmu(version), tmp_path / "unzipped"), fmi_type=fmi_type, stop_time=0.01, start_values={name: value},
                     logger=lambda *args: messages.append(args[-1].decode()))
    assert messages == [message]


def test_values_at_the_bounds_are_taken(fmu3):
    at_bounds = {"m1": 1e6, "l2": 1e-6, "J1": 0.0, "g": -1e3, "qdot2_start": 1e3, "t_load": 0.0, "max_step": 1.0}
    with PlantFmu(fmu3) as plant:
        plant.set_parameters(at_bounds)
        assert plant.reset().qdot[1] == 1e3


def test_the_wrapper_names_the_parameter_and_its_bound(fmu3):
    with PlantFmu(fmu3) as plant:
        plant.set_parameters({"d2_omega1": -2e6})
        with pytest.raises(PlantParameterError, match=r"'d2_omega1'.*must be >= -1e\+06 \(its declared min\)"):
            plant.reset()
