"""A bad scenario file: one clear line naming the file, the key and the problem, exit code 2, no
traceback, and no run folder written."""

import dataclasses
import sys
from pathlib import Path

import pytest

from sofntsm.cli import EXIT_BAD_INPUT, main

PAPER = (Path(__file__).parents[2] / "scenarios" / "paper.toml").resolve()


def variant(tmp_path: Path, text: str, name: str = "bad.toml") -> Path:
    """A scenario that is the paper's with the given TOML merged over it."""
    path = tmp_path / name
    path.write_text(f'include = "{PAPER}"\n{text}')
    return path


def run_cli(capsys, tmp_path, scenario: Path, *extra: str):
    out_dir = tmp_path / "out"
    code = main(["run", str(scenario), "--out", str(out_dir), *extra])
    captured = capsys.readouterr()
    return code, captured.err.strip().splitlines(), out_dir


@pytest.mark.parametrize("text, key, problem", [
    # unknown keys, at any depth
    ("[plant]\nm3 = 1.0\n", "plant.m3", "unknown key"),
    ("[controllers.sofntsm]\ngain = 3\n", "controllers.sofntsm.gain", "unknown key"),
    ("[controllers.pid]\n", "controllers.pid", "unknown key"),
    ("[sensors]\n", "sensors", "unknown key"),
    # wrong types
    ('[plant]\nm1 = "heavy"\n', "plant.m1", "expected a number"),
    ("[controllers.sofntsm]\np = 5.0\n", "controllers.sofntsm.p", "expected an integer"),
    ('[controllers.sofntsm]\nk1 = 3.0\n', "controllers.sofntsm.k1", "expected an array"),
    ("[scenario]\ncontroller = \"lqr\"\n", "scenario.controller", "is not one of"),
    # physically inadmissible values (the FMU's parameters are the FMU's to check, when configured)
    ("[plant]\nm2 = -1.5\n", "plant.m2", "must be >= 1e-06 (the FMU's min), got -1.5"),
    ("[plant.load_change]\nm2 = 0.0\n", "plant.load_change.m2", "must be >= 1e-06 (the FMU's min), got 0.0 (the FMU's m2_load)"),
    ("[plant.load_change]\nmass = 1.0\n", "plant.load_change.mass", "neither mass_load (the value of mass from t_s on) nor"),
    ("[plant]\nl2 = 0.0\n", "plant.l2", "must be >= 1e-06 (the FMU's min), got 0.0"),
    ("[plant]\nq0 = [0.2, nan]\n", "plant.q0[1]", "must be finite"),
    ("[plant]\nqdot0 = [0.0]\n", "plant.qdot0", "expected 2 values"),
    # gain matrices of the wrong size
    ("[controllers.sofntsm]\nk1 = [3.0, 3.0, 3.0]\n", "controllers.sofntsm.k1", "k1 has 3 entries"),
    ("[controllers.computed_torque]\nkp = [100.0]\n", "controllers.computed_torque.kp", "kp has 1 entries"),
    # p and q that break 1/2 < q/p < 1 or are not odd
    ("[controllers.sofntsm]\np = 5\nq = 5\n", "controllers.sofntsm.q", "q/p must lie in (1/2, 1)"),
    ("[controllers.sofntsm]\np = 7\nq = 3\n", "controllers.sofntsm.q", "q/p must lie in (1/2, 1)"),
    ("[controllers.sofntsm]\np = 6\nq = 5\n", "controllers.sofntsm.p", "p must be a positive odd integer"),
    # what the plant FMU does not offer
    ("[plant]\nload_change = 1\n", "plant.load_change", "expected a table"),
    ("[[plant.disturbance]]\njoint = 3\n", "plant.disturbance[0].joint", "must be 1..2"),
    ("[[plant.disturbance]]\njoint = 1\nsinusoids = [" + "{ amplitude = 1.0, omega_rad_s = 1.0 }, " * 5 + "]\n",
     "plant.disturbance[0].sinusoids[4].amplitude", "more sinusoid terms than the plant FMU offers for joint 1 (4: d1_amp1..d1_amp4)"),
    # the reference
    ('[[reference.joints]]\nterms = [{ type = "ramp", slope = 1.0 }]\n', "reference.joints", "expected 2 joints"),
])
def test_bad_value_is_one_line_naming_file_key_and_problem(capsys, tmp_path, text, key, problem):
    scenario = variant(tmp_path, text)
    code, lines, out_dir = run_cli(capsys, tmp_path, scenario)
    assert code == EXIT_BAD_INPUT
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"sofntsm run: {scenario}: {key}:"), lines[0]
    assert problem in lines[0]
    assert "Traceback" not in lines[0]
    assert not out_dir.exists()


def test_missing_value(capsys, tmp_path):
    scenario = tmp_path / "short.toml"
    scenario.write_text(PAPER.read_text().replace("duration_s = 5.0\n", ""))
    code, lines, _ = run_cli(capsys, tmp_path, scenario)
    assert code == EXIT_BAD_INPUT and len(lines) == 1
    assert lines[0] == f"sofntsm run: {scenario}: scenario.duration_s: missing"


def test_missing_table(capsys, tmp_path):
    scenario = tmp_path / "nomodel.toml"
    text = PAPER.read_text()
    scenario.write_text(text[: text.index("[model]")] + text[text.index("# eq. (23)"):])
    code, lines, _ = run_cli(capsys, tmp_path, scenario)
    assert code == EXIT_BAD_INPUT and lines == [f"sofntsm run: {scenario}: model: missing"]


def test_not_toml_and_no_file(capsys, tmp_path):
    broken = tmp_path / "broken.toml"
    broken.write_text("[scenario\nname = 1\n")
    code, lines, _ = run_cli(capsys, tmp_path, broken)
    assert code == EXIT_BAD_INPUT and len(lines) == 1 and "not valid TOML" in lines[0]
    code, lines, _ = run_cli(capsys, tmp_path, tmp_path / "absent.toml")
    assert code == EXIT_BAD_INPUT and lines == [f"sofntsm run: {tmp_path / 'absent.toml'}: no such file"]


def test_error_in_an_included_file_names_that_file(capsys, tmp_path):
    base = tmp_path / "base.toml"
    base.write_text(PAPER.read_text().replace("q0 = [0.2, 2.1] ", "q0 = [0.2, inf] "))
    child = tmp_path / "child.toml"
    child.write_text(f'include = "{base.name}"\n[scenario]\nname = "child"\n')
    code, lines, _ = run_cli(capsys, tmp_path, child)
    assert code == EXIT_BAD_INPUT and len(lines) == 1
    assert lines[0].startswith(f"sofntsm run: {base.resolve()}: plant.q0[1]: must be finite")


def test_bad_duration_on_the_command_line(capsys, tmp_path):
    code, lines, _ = run_cli(capsys, tmp_path, PAPER, "--duration", "-1")
    assert code == EXIT_BAD_INPUT and "--duration -1: must be a finite time > 0 s" in lines[0]


def _with_model(tmp_path, model: str, name: str = "urdf.toml") -> Path:
    """The paper scenario with its [model] table replaced (an include would merge the tables)."""
    text = PAPER.read_text()
    path = tmp_path / name
    path.write_text(text[: text.index("[model]")] + model + "\n" + text[text.index("# eq. (23)"):])
    return path


def test_a_urdf_model_file_that_is_not_there(capsys, tmp_path):
    scenario = _with_model(tmp_path, '[model]\ntype = "urdf"\nurdf = "no_such_arm.urdf"\n')
    code, lines, _ = run_cli(capsys, tmp_path, scenario)
    assert code == EXIT_BAD_INPUT and len(lines) == 1
    assert lines[0].startswith(f"sofntsm run: {scenario}: model.urdf: no such file: {tmp_path / 'no_such_arm.urdf'} nor ")


def test_a_urdf_model_without_pinocchio_is_one_line(capsys, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "pinocchio", None)  # import pinocchio raises ImportError
    scenario = _with_model(tmp_path, '[model]\ntype = "urdf"\nurdf = "two_link_paper.urdf"\n')
    code, lines, _ = run_cli(capsys, tmp_path, scenario)
    assert code == EXIT_BAD_INPUT
    assert lines == [f"sofntsm run: {scenario}: model.urdf: a URDF model needs Pinocchio: install the urdf extra "
                     "(pip install 'sofntsm-hil[urdf]')"]


def test_a_urdf_model_takes_no_two_link_keys(capsys, tmp_path):
    scenario = _with_model(tmp_path, '[model]\ntype = "urdf"\nurdf = "two_link_paper.urdf"\nm1 = 0.4\n')
    code, lines, _ = run_cli(capsys, tmp_path, scenario)
    assert code == EXIT_BAD_INPUT and lines[0].startswith(f"sofntsm run: {scenario}: model.m1: unknown key")


def test_a_model_of_another_joint_count_than_the_plant_fmu(fmu3):
    from controller.urdf_model import UrdfModel
    from core.plant_setup import configure_plant
    from core.scenario import ScenarioError, load_scenario
    from plant_fmu.plant import PlantFmu

    paper = load_scenario(PAPER)
    six = dataclasses.replace(paper, model=UrdfModel(PAPER.parents[1] / "controller" / "models" / "six_joint_arm.urdf"))
    with PlantFmu(fmu3) as plant, pytest.raises(ScenarioError) as error:
        configure_plant(plant, six)
    assert str(error.value) == f"{PAPER}: model: has 6 joints, the plant FMU {fmu3.name} has 2"
