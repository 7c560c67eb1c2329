"""Generated bad files, per field of the records the scenario and drive files are checked against: a
wrong type, a value below and one above its bounds, an unknown key in each table. Each is refused by
`sofntsm run` with exit 2 and one line naming the file and the full key."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest
import tomli_w
from msgspec import inspect

from bridge.cia402.config import JointDrive, Timing
from bridge.drive_config import DEFAULT_DRIVE_CONFIG, BusTable
from core import scenario_schema as schema
from sofntsm.cli import EXIT_BAD_INPUT, main

PAPER = (Path(__file__).parents[2] / "scenarios" / "paper.toml").resolve()
# Each record, where its table sits, and a valid table to start from where the paper has none.
SCENARIO_RECORDS = [
    (schema.RunTable, ("scenario",), {}), (schema.TwoLinkTable, ("model",), {}), (schema.PlantTable, ("plant",), {}),
    (schema.LoadChangeTable, ("plant", "load_change"), {}), (schema.HardwareTable, ("hardware",), {}),
    (schema.NoiseTable, ("measurement", "noise"), {"type": "gaussian", "variance": 1e-6, "hold_s": 1e-3, "seed": 1}),
    (schema.QuantizerTable, ("measurement", "quantizer"), {"q_lsb_rad": 1e-4, "qdot_lsb_rad_s": 1e-3}),
]
# Records of entries of arrays of tables: (record, key of the entry, a valid entry, the scenario's tables holding it).
STILL = {"terms": [{"type": "constant", "value": 1.0}]}
ENTRY_RECORDS = [
    (schema.DisturbanceTable, "plant.disturbance[0]", {"joint": 1},
     lambda entry: {"plant": {"disturbance": [entry]}}),
    (schema.DisturbanceSinusoid, "plant.disturbance[0].sinusoids[0]", {"amplitude": 1.0, "omega_rad_s": 1.0},
     lambda entry: {"plant": {"disturbance": [{"joint": 1, "sinusoids": [entry]}]}}),
    (schema.ConstantTerm, "reference.joints[0].terms[0]", {"type": "constant", "value": 1.0},
     lambda entry: {"reference": {"joints": [{"terms": [entry]}, STILL]}}),
    (schema.ExponentialTerm, "reference.joints[0].terms[0]", {"type": "exponential", "amplitude": 1.0, "rate": 1.0},
     lambda entry: {"reference": {"joints": [{"terms": [entry]}, STILL]}}),
    (schema.SinusoidTerm, "reference.joints[0].terms[0]", {"type": "sinusoid", "amplitude": 1.0, "omega_rad_s": 1.0},
     lambda entry: {"reference": {"joints": [{"terms": [entry]}, STILL]}}),
    (schema.MinJerkSegmentTable, "reference.joints[0].terms[0].segments[0]",
     {"t_start": 0.0, "t_end": 1.0, "q_start": 0.0, "q_end": 1.0},
     lambda entry: {"reference": {"joints": [{"terms": [{"type": "min_jerk", "segments": [entry]}]}, STILL]}}),
]
DRIVE_RECORDS = [(BusTable, "bus"), (Timing, "timing"), (JointDrive, "joints[0]")]


def _numbers(record: type):
    """(name, kind, bounds, is_array) of each numeric field of a record."""
    for field in inspect.type_info(record).fields:
        info, array = field.type, False
        if isinstance(info, inspect.Metadata):
            info = info.type
        if isinstance(info, inspect.UnionType):
            info = next(t for t in info.types if not isinstance(t, inspect.NoneType))
        if isinstance(info, inspect.VarTupleType):
            info, array = info.item_type, True
        if isinstance(info, inspect.Metadata):
            info = info.type
        if isinstance(info, (inspect.IntType, inspect.FloatType)):
            yield field.name, info, array


def _bad_values(info) -> list[tuple[str, object, str]]:
    """(what, value, problem) for one numeric field."""
    integer = isinstance(info, inspect.IntType)
    cases = [("wrong type", "ten", "expected an integer" if integer else "expected a number")]
    if info.ge is not None:
        cases.append(("below", info.ge - max(abs(info.ge), 1), f"must be >= {info.ge}"))
    if info.gt is not None:
        cases.append(("at the open bound", info.gt, f"must be > {info.gt}"))
    if info.le is not None:
        cases.append(("above", info.le * 10 + 1 if integer else info.le * 10 + 1.0, f"must be <= {info.le}"))
    if not integer:
        cases.append(("infinite", float("inf"), "must be"))
    return cases


def _scenario_cases():
    for record, where, base in SCENARIO_RECORDS:
        key = ".".join(where)
        for name, info, array in _numbers(record):
            for what, value, problem in _bad_values(info):
                yield pytest.param(_nested(where), {**base, name: [value, 1.0] if array else value},
                                   f"{key}.{name}" + ("[0]" if array else ""), problem, id=f"{key}.{name}: {what}")
        yield pytest.param(_nested(where), {**base, "bogus": 1}, f"{key}.bogus", "unknown key", id=f"{key}: unknown key")
    for record, key, base, wrap in ENTRY_RECORDS:
        for name, info, array in _numbers(record):
            for what, value, problem in _bad_values(info):
                yield pytest.param(wrap, {**base, name: value}, f"{key}.{name}", problem,
                                   id=f"{record.__name__} {key}.{name}: {what}")
        yield pytest.param(wrap, {**base, "bogus": 1}, f"{key}.bogus", "unknown key",
                           id=f"{record.__name__} {key}: unknown key")


def _nested(where: tuple[str, ...]):
    def wrap(table: dict) -> dict:
        for part in reversed(where):
            table = {part: table}
        return table
    return wrap


@pytest.mark.parametrize("wrap, table, key, problem", list(_scenario_cases()))
def test_generated_bad_scenario_is_one_line_naming_the_key(capsys, tmp_path, wrap, table, key, problem):
    scenario = tmp_path / "bad.toml"
    scenario.write_text(f'include = "{PAPER}"\n' + tomli_w.dumps(wrap(table)))
    code = main(["run", str(scenario), "--bus", "direct", "--out", str(tmp_path / "out")])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == EXIT_BAD_INPUT and len(lines) == 1, lines
    assert lines[0].startswith(f"sofntsm run: {scenario}: {key}: "), lines[0]
    assert problem in lines[0], lines[0]


@pytest.mark.parametrize("text, key, problem", [
    ("[model]\nl2 = 9223372036854775808\n", "model.l2", "must be <= 1000000.0"),
    ("[scenario]\nduration_s = 1e308\n", "scenario.duration_s", "must be <= 1000000.0"),
    ("[scenario]\nduration_s = 1e-4\n", "scenario.duration_s", "is shorter than one period"),
    ("[controllers.sofntsm]\nmu = 1e-300\n", "controllers.sofntsm.mu", "must be 0 or at least 1e-06"),
    ("[controllers.sofntsm]\nk1 = [1e-300, 3.0]\n", "controllers.sofntsm.k1[0]", "must be 0 or at least 1e-06"),
    ("[controllers.sofntsm]\nk1 = [3.0, inf]\n", "controllers.sofntsm.k1[1]", "must be finite, got inf"),
    ("[controllers.computed_torque]\nkp = [1e308, 1.0]\n", "controllers.computed_torque.kp[0]",
     "must be <= 1000000.0, got 1e+308"),
    ("[controllers.sofntsm]\nmu = 1e7\n", "controllers.sofntsm.mu", "must be <= 1000000.0"),
    ("[plant]\nq0 = [9223372036854775808, 0.0]\n", "plant.q0[0]", "must be <= 100.0"),
    ("[plant]\nqdot0 = [0.0, -1e308]\n", "plant.qdot0[1]", "must be >= -1000.0"),
    ("[plant]\nq0 = [0.0]\n", "plant.q0", "expected 2 values (one per joint), got 1"),
    ("[[plant.disturbance]]\njoint = 1\noffset = 1e308\n", "plant.disturbance[0].offset", "must be <= 1000000.0"),
    ("[[plant.disturbance]]\njoint = 3\n", "plant.disturbance[0].joint", "must be 1..2, got 3"),
    ("[[plant.disturbance]]\njoint = 1\nsinusoids = [{ amplitude = 1.0 }]\n", "plant.disturbance[0].sinusoids[0]",
     "give exactly one of omega_rad_s or frequency_hz"),
    ("[[plant.disturbance]]\njoint = 1\nsinusoids = [{ amplitude = 1.0, frequency_hz = nan }]\n",
     "plant.disturbance[0].sinusoids[0].frequency_hz", "must be finite, got nan"),
    ("[reference]\njoints = [{ terms = [{ type = \"sinusoid\", amplitude = 1e308, omega_rad_s = 1.0 }] }, "
     "{ terms = [{ type = \"constant\", value = 1.0 }] }]\n", "reference.joints[0].terms[0].amplitude", "must be <= 1000.0"),
    ("[reference]\njoints = [{ terms = [{ type = \"min_jerk\", segments = [{ t_start = 0.0, t_end = 1e-300, "
     "q_start = 0.0, q_end = 1.0 }] }] }, { terms = [{ type = \"constant\", value = 1.0 }] }]\n",
     "reference.joints[0].terms[0].segments[0].t_end", "the move must last at least 1e-06 s"),
    ("[controllers.sofntsm]\np = 10000001\n", "controllers.sofntsm.p", "must be <= 1000000, got 10000001"),
    ("[controllers.sofntsm]\nmu = -1.0\n", "controllers.sofntsm.mu", "mu must be a positive number"),
    ("[controllers.mobayen]\nk = nan\n", "controllers.mobayen.k", "must be finite, got nan"),
    ("[hardware]\ntorque_limit_nm = [inf, 1.0]\n", "hardware.torque_limit_nm[0]", "must be finite, got inf"),
    ("[hardware]\ntorque_limit_nm = [1.0]\n", "hardware.torque_limit_nm", "expected 2 values"),
    ('[hardware]\nactuation = "later"\n', "hardware.actuation", "must be 'immediate' or 'next_period'"),
    ("[controllers.boukattaya]\nbogus = 1\n", "controllers.boukattaya.bogus", "unknown key"),
    ("bogus = 1\n", "bogus", "unknown key"),
])
def test_named_bad_scenario_values(capsys, tmp_path, text, key, problem):
    scenario = tmp_path / "bad.toml"
    scenario.write_text(f'include = "{PAPER}"\n{text}')
    code = main(["run", str(scenario), "--bus", "direct", "--out", str(tmp_path / "out")])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == EXIT_BAD_INPUT and len(lines) == 1, lines
    assert lines[0].startswith(f"sofntsm run: {scenario}: {key}: "), lines[0]
    assert problem in lines[0], lines[0]


def _drive_cases():
    for record, key in DRIVE_RECORDS:
        for name, info, _ in _numbers(record):
            for what, value, problem in _bad_values(info):
                yield pytest.param(key, name, value, f"{key}.{name}", problem, id=f"{key}.{name}: {what}")
        yield pytest.param(key, "bogus", 1, f"{key}.bogus", "unknown key", id=f"{key}: unknown key")
    yield pytest.param("", "bogus", 1, "bogus", "unknown key", id="top level: unknown key")


@pytest.mark.parametrize("where, name, value, key, problem", list(_drive_cases()))
def test_generated_bad_drive_file_is_one_line_naming_the_key(capsys, tmp_path, where, name, value, key, problem):
    drives = tomllib.loads(DEFAULT_DRIVE_CONFIG.read_text())
    drives["eds"] = str(DEFAULT_DRIVE_CONFIG.parent / drives["eds"])
    table = drives["joints"][0] if where == "joints[0]" else drives[where] if where else drives
    table[name] = value
    path = tmp_path / "drives.toml"
    path.write_text(tomli_w.dumps(drives))
    code = main(["run", str(PAPER), "--bus", "virtual", "--drives", str(path), "--out", str(tmp_path / "out")])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == EXIT_BAD_INPUT and len(lines) == 1, lines
    assert lines[0].startswith(f"sofntsm run: {path}: {key}: "), lines[0]
    assert problem in lines[0], lines[0]
