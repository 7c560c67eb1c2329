"""Bad input, each one clear line: a URDF that is no serial arm of revolute and prismatic joints
(sofntsm fmu build exits 2 naming file, element and problem), parameters the FMU refuses (naming the
parameter), a damaged arm file among the resources (instantiation refused, naming it)."""

import zipfile

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave

from plant_fmu.plant import PlantFmu, PlantParameterError
from plant_fmu.urdf.urdf_reader import UrdfError, read_urdf
from sofntsm.cli import main
from tests.plant_fmu.urdf.conftest import MIXED_ARM, SIX_JOINT_ARM
from tests.plant_fmu.urdf.fmu_access import fmi3_instance

LINK = '<link name="{0}"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>'


def joint(name, parent, child, kind="revolute", extra=""):
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<axis xyz="0 0 1"/>{extra}</joint>')


def urdf(tmp_path, *elements, links=("base", "a", "b", "c")):
    path = tmp_path / "arm.urdf"
    path.write_text('<robot name="r" xmlns:drake="http://drake.mit.edu">'
                    + "".join(LINK.format(name) for name in links) + "".join(elements) + "</robot>")
    return path


CASES = {
    "branching": ((joint("j1", "base", "a"), joint("j2", "a", "b"), joint("j3", "a", "c")),
                  "link 'a' branches into joints ['j2', 'j3']"),
    "continuous": ((joint("j1", "base", "a", "continuous"),), "joint 'j1': type 'continuous' is not supported"),
    "no moving joint": ((joint("j1", "base", "a", "fixed"),), "has 0 revolute or prismatic joints"),
    "zero axis": ((joint("j1", "base", "a", extra='<axis xyz="0 0 0"/>').replace('<axis xyz="0 0 1"/>', ""),),
                  "joint 'j1' <axis> xyz: must not be zero"),
    "bad origin": ((joint("j1", "base", "a", extra='<origin xyz="0 1"/>'),),
                   "joint 'j1' <origin> xyz='0 1': must be 3 finite numbers"),
    "limits reversed": ((joint("j1", "base", "a", extra='<limit lower="1" upper="-1" effort="1" velocity="1"/>'),),
                        "joint 'j1' <limit>: lower 1.0 is above upper -1.0"),
    "negative damping": ((joint("j1", "base", "a", extra='<dynamics damping="-1"/>'),),
                         "joint 'j1': damping must be >= 0"),
    "two roots": ((joint("j1", "base", "a"),), "a serial arm has one root link"),
    "unknown child": ((joint("j1", "base", "nowhere"),), "<parent link> and <child link> must name links"),
    "rotor of no joint": ((joint("j1", "base", "a"), '<transmission><joint name="j9"/><actuator>'
                           '<drake:rotor_inertia value="1"/></actuator></transmission>'),
                          "rotor inertia names no revolute or prismatic joint: ['j9']"),
}


@pytest.mark.parametrize("case", CASES, ids=list(CASES))
def test_a_urdf_that_is_no_serial_arm_is_one_clear_line(tmp_path, case, capsys):
    elements, problem = CASES[case]
    # the links the joints name, and one more (a second root) where the case is about roots
    links = ("base", "a", "b", "c") if case in ("branching", "two roots") else ("base", "a")
    path = urdf(tmp_path, *elements, links=links)
    with pytest.raises(UrdfError) as error:
        read_urdf(path)
    assert problem in str(error.value) and str(path) in str(error.value)
    assert main(["fmu", "build", "--urdf", str(path), "-o", str(tmp_path / "arm.fmu")]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and problem in lines[0]
    assert not (tmp_path / "arm.fmu").exists()


def test_more_joints_than_the_fmu_takes_is_refused(tmp_path):
    names = [f"l{i}" for i in range(14)]
    path = urdf(tmp_path, *(joint(f"j{i}", names[i], names[i + 1]) for i in range(13)), links=names)
    with pytest.raises(UrdfError, match="has 13 revolute or prismatic joints; the plant FMU takes 1..12"):
        read_urdf(path)


def test_fmu_build_writes_the_fmu_and_prints_its_path(tmp_path, capsys):
    output = tmp_path / "mixed.fmu"
    assert main(["fmu", "build", "--urdf", str(MIXED_ARM), "--fmi", "2", "-o", str(output)]) == 0
    assert capsys.readouterr().out.strip() == str(output)
    with PlantFmu(output) as plant:
        assert plant.fmi_version == 2 and plant.n_joints == 4


@pytest.mark.parametrize("name, value, problem", [
    ("q1_start", 3.5, "must be within the joint's <limit lower upper>"),  # turn: [-3, 3] rad
    ("q2_start", -0.6, "must be within the joint's <limit lower upper>"),  # lift: [-0.5, 0.5] m
    ("payload_mass", -1.0, "must be >= 0"),
    ("max_step", 0.0, "must be > 0"),
    ("friction_velocity", -1e-3, "must be > 0"),
    ("g", float("nan"), "must be finite"),
])
def test_inadmissible_parameter_is_refused_naming_it(urdf_fmu, name, value, problem):
    with PlantFmu(urdf_fmu(MIXED_ARM, 3)) as plant:
        plant.set_parameters({name: value})
        with pytest.raises(PlantParameterError, match=f"{name}.*{problem}"):
            plant.reset()


def test_parameters_of_joints_the_arm_lacks_are_not_offered(urdf_fmu):
    with PlantFmu(urdf_fmu(MIXED_ARM, 3)) as plant:
        with pytest.raises(PlantParameterError, match="q5_start.*no such variable"):
            plant.set_parameters({"q5_start": 0.0})


def test_the_structural_parameter_is_the_urdf_joint_count(urdf_fmu, tmp_path):
    with fmi3_instance(urdf_fmu(MIXED_ARM, 3), tmp_path) as (fmu, vr):
        assert fmu.getUInt64([vr["n_joints"]]) == [4]
        fmu.setUInt64([vr["n_joints"]], [4])
        with pytest.raises(FMICallException):
            fmu.setUInt64([vr["n_joints"]], [5])
        with pytest.raises(FMICallException):  # an array given the wrong number of values
            fmu.setFloat64([vr["tau"]], [1.0, 2.0])
        fmu.enterInitializationMode()
        with pytest.raises(FMICallException):
            fmu.setUInt64([vr["n_joints"]], [4])  # structural: before initialization only


@pytest.mark.parametrize("count, problem", [(7, "fewer joint lines than joints"),
                                            (5, "its joint count is not the compiled dynamics' (arm_aba.h): "
                                                "the FMU is damaged")])
def test_a_damaged_arm_file_refuses_instantiation_naming_it(urdf_fmu, tmp_path, count, problem):
    damaged = tmp_path / "damaged.fmu"
    with zipfile.ZipFile(urdf_fmu(SIX_JOINT_ARM, 3)) as source, zipfile.ZipFile(damaged, "w") as target:
        for item in source.infolist():
            content = source.read(item)
            if item.filename == "resources/arm.txt":
                content = content.replace(b"sofntsm-urdf-arm 1 6", f"sofntsm-urdf-arm 1 {count}".encode())
            target.writestr(item, content)
    description = read_model_description(damaged)
    fmu = FMU3Slave(guid=description.guid, unzipDirectory=extract(damaged, tmp_path / "unzipped"),
                    modelIdentifier=description.coSimulation.modelIdentifier)
    messages = []
    with pytest.raises(Exception, match="Failed to instantiate"):
        fmu.instantiate(logMessage=lambda env, status, category, message: messages.append(message.decode()))
    assert len(messages) == 1 and messages[0].endswith(f"arm.txt: {problem}")
