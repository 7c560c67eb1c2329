"""scenarios/six_joint.toml: the six-joint arm's plant FMU built from its true URDF, SOFNTSM with n = 6 on
the nominal URDF model tracking through the run, the payload reaching the FMU, the paper's baselines
and computed torque under `compare`, and the bus refusals in one line."""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import numpy as np
import pytest

from core.scenario import load_scenario
from sofntsm.cli import EXIT_BAD_INPUT, EXIT_OK, main
from sofntsm.run import run_direct

ROOT = Path(__file__).parents[2]
SIX_JOINT = ROOT / "scenarios" / "six_joint.toml"
G = 9.81  # m/s^2, the URDF FMU's default g

pytest.importorskip("pinocchio")


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(SIX_JOINT)


@pytest.fixture(scope="module")
def loaded_run(scenario):
    return run_direct(scenario, "sofntsm")


def without_payload(tmp_path: Path) -> Path:
    path = tmp_path / "no_payload.toml"
    path.write_text(f'include = "{SIX_JOINT}"\n[plant.load_change]\npayload_mass = 0.0\n')
    return path


def _masses(urdf: Path) -> dict[str, float]:
    return {link.get("name"): float(link.find("inertial/mass").get("value"))
            for link in ElementTree.parse(urdf).getroot().iter("link") if link.find("inertial") is not None}


def test_the_plant_is_the_true_urdf_with_10_to_20_percent_mass_errors(scenario):
    assert scenario.n_joints == 6 and scenario.plant.urdf.name == "six_joint_arm_true.urdf"
    true, nominal = _masses(scenario.plant.urdf), _masses(scenario.model.path)
    assert true.keys() == nominal.keys() and len(true) == 6
    errors = [abs(true[link] / nominal[link] - 1.0) for link in true]
    assert all(0.1 - 1e-9 <= error <= 0.2 + 1e-9 for error in errors), errors


def test_the_reference_stays_inside_the_joint_limits(scenario):
    limits = [(float(j.find("limit").get("lower")), float(j.find("limit").get("upper")))
              for j in ElementTree.parse(scenario.plant.urdf).getroot().iter("joint") if j.get("type") == "revolute"]
    q_d = scenario.reference.sample_many(np.arange(scenario.n_steps + 1) * scenario.period_s).q
    lower, upper = np.array(limits).T
    assert np.all(q_d > lower + 0.5) and np.all(q_d < upper - 0.5)


def test_sofntsm_tracks_the_six_joints_through_the_run(scenario, loaded_run):
    """Bounds: from the initial error of 0.05 rad the errors have converged by 1 s; from then on every
    joint stays within 0.02 rad (the payload pickup at 3.5 s is the largest excursion, 13 mrad on the
    wrist pitch), and at rest at the end within 2 mrad. Computed torque on the same nominal model misses
    both on the wrist (0.12 rad), so the bounds tell tracking under the model errors from its absence."""
    trace = loaded_run.result.trace
    assert loaded_run.result.safe_stop is None and trace.length == scenario.n_steps
    t, error = trace["t"], np.abs(trace["q_desired"] - trace["q_true"])
    assert error[0].max() == pytest.approx(0.05, abs=1e-3)
    assert np.all(error[t >= 1.0].max(axis=0) < 0.02), error[t >= 1.0].max(axis=0)
    assert np.all(error[t >= 7.5].max(axis=0) < 2e-3), error[t >= 7.5].max(axis=0)
    assert set(loaded_run.metrics.to_dict()["iae"]) == {f"joint{j}" for j in range(1, 7)}


def _payload_gravity_torque(model, q: np.ndarray, mass_kg: float, point_in_flange: np.ndarray) -> np.ndarray:
    """m g dz/dq of a point mass at the flange (z of the point by the nominal kinematics, central
    differences): the torque that holds it at rest at q."""
    import pinocchio as pin

    pinocchio_model = model.pinocchio_model
    data = pinocchio_model.createData()

    def height(qk):
        pin.forwardKinematics(pinocchio_model, data, qk)
        return data.oMi[model.n_joints].act(point_in_flange)[2]

    h, eye = 1e-6, np.eye(model.n_joints)
    return mass_kg * G * np.array([(height(q + h * eye[j]) - height(q - h * eye[j])) / (2 * h)
                                   for j in range(model.n_joints)])


def test_the_payload_reaches_the_urdf_fmu(scenario, loaded_run, tmp_path):
    """The load change's payload_mass and payload_com_x are the URDF FMU's parameters: the FMU reports
    the mass from 3.5 s, and at rest at the end the controller holds the payload's weight, the torque
    the kinematics give a 1.5 kg point 0.08 m out on the flange (13.8 N m on the shoulder pitch)."""
    assert scenario.plant_parameters["payload_mass"] == 1.5 and scenario.plant_parameters["payload_com_x"] == 0.08
    trace = loaded_run.result.trace
    t, mass = trace["t"], trace["payload_mass_actual"]
    assert np.all(mass[t < 3.5 - 1e-9] == 0.0) and np.all(mass[t > 3.5 + 1e-9] == 1.5)
    assert any(re.match(r"load change, payload 1\.5 kg at \(0\.08, 0, 0\) m", e.text) for e in loaded_run.result.events)

    unloaded = run_direct(load_scenario(without_payload(tmp_path)), "sofntsm").result.trace
    at_rest = t >= 7.5
    held = trace["tau_applied"][at_rest].mean(axis=0) - unloaded["tau_applied"][at_rest].mean(axis=0)
    expected = _payload_gravity_torque(scenario.model, trace["q_true"][-1], 1.5, np.array([0.08, 0.0, 0.0]))
    assert abs(expected[1]) > 10.0  # a test of the weight, not of noise
    np.testing.assert_allclose(held, expected, atol=0.15)


def test_compare_runs_sofntsm_the_baselines_and_computed_torque(tmp_path, capsys):
    controllers = ["sofntsm", "boukattaya", "mobayen", "computed_torque"]
    out = tmp_path / "compare"
    code = main(["compare", str(SIX_JOINT), "--bus", "direct", "--duration", "0.5", "--rerun", "none",
                 "--out", str(out), "--controllers", *controllers])
    assert code == EXIT_OK, capsys.readouterr().err
    table = (out / "table.txt").read_text()
    for name in controllers:
        assert re.search(rf"^{name}\s", table, re.M), table
        summary = json.loads((out / name / "metrics.json").read_text())
        assert summary["safe_stop"] is None and summary["duration_s"] == pytest.approx(0.5)
        assert sorted(summary["metrics"]["iae"]) == [f"joint{j}" for j in range(1, 7)]
    assert "Joint 6" in table


def test_over_the_default_drive_file_the_joint_count_is_refused_in_one_line(tmp_path, capsys):
    code = main(["run", str(SIX_JOINT), "--duration", "0.01", "--rerun", "none", "--out", str(tmp_path / "out")])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == EXIT_BAD_INPUT and len(lines) == 1, lines
    assert "virtual_two_link.toml: joints: configures 2 drives, the plant has 6 joints" in lines[0]
    assert not (tmp_path / "out").exists()


def six_cia402_drives(tmp_path: Path) -> Path:
    """The shipped two-drive file with four more drives of the elbow's kind (node ids 3-6), on one bus."""
    text = (ROOT / "bridge" / "drives" / "virtual_two_link.toml").read_text()
    text = text.replace('eds = "../', f'eds = "{ROOT}/bridge/')
    elbow = text[text.rindex("[[joints]]"):]
    for node in range(3, 7):
        text += "\n" + elbow.replace('name = "elbow"', f'name = "joint{node}"').replace("node_id = 2", f"node_id = {node}")
    path = tmp_path / "six_drives.toml"
    path.write_text(text)
    return path


def test_six_cia402_drives_on_one_classic_bus_are_refused_by_the_bus_load_in_one_line(tmp_path, capsys):
    drives = six_cia402_drives(tmp_path)
    code = main(["run", str(SIX_JOINT), "--drives", str(drives), "--duration", "0.01", "--rerun", "none",
                 "--out", str(tmp_path / "out")])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == EXIT_BAD_INPUT and len(lines) == 1, lines
    assert f"{drives}: bus.max_load_percent: " in lines[0] and "over the 100 % allowed" in lines[0], lines[0]
    assert not (tmp_path / "out").exists()


def test_the_trace_draws_the_urdf_arm_moving_with_the_run(loaded_run, tmp_path):
    """trace.rrd of the run: the nominal URDF's links, and every joint's transform at every period
    from the plant's angles (the elbow's, about y, checked against q_true)."""
    pytest.importorskip("rerun")
    from sofntsm.rerun_log import write_run_rrd
    from tests.rerun.rrd import entity_paths, entity_rows

    path = write_run_rrd(loaded_run, tmp_path)
    trace = loaded_run.result.trace
    entities = entity_paths(path)
    for link in ("shoulder", "upper_arm", "forearm", "wrist_1", "wrist_2", "flange"):
        assert f"/arm/six_joint_arm/visual_geometries/{link}/visual_0" in entities
    for joint in loaded_run.scenario.model.joint_names:
        assert len(entity_rows(path, f"/arm/six_joint_arm/joints/{joint}")["sim_time"]) == trace.length
    elbow = np.array([row[0] for row in entity_rows(path, "/arm/six_joint_arm/joints/elbow")["Transform3D:quaternion"]])
    angle = trace["q_true"][:, 2]
    np.testing.assert_allclose(elbow, np.column_stack([0 * angle, np.sin(angle / 2), 0 * angle, np.cos(angle / 2)]),
                               atol=1e-6)
