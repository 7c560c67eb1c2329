"""The URDF FMU's parameters declare min, max and unit (a joint's start position within its URDF
limits too), and the FMU refuses a value outside them, naming the variable and the bound, for a host
that ignores the declaration."""

import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException

from tests.plant_fmu.urdf.conftest import MIXED_ARM, SIX_JOINT_ARM

NO_MIN = {"max_step"}  # > 0, and the sub-step limit per communication step (as the two-link FMU's)


def parameters(path) -> dict:
    return {v.name: v for v in read_model_description(path).modelVariables
            if v.causality == "parameter" and v.type in ("Float64", "Real")}


@pytest.mark.parametrize("fmi_version", [3, 2])
def test_every_parameter_declares_min_max_and_unit(urdf_fmu, fmi_version):
    declared = parameters(urdf_fmu(MIXED_ARM, fmi_version))
    assert len(declared) == 8 + 4 * 15  # 8 of the arm, and per joint q, qdot start and 13 disturbance terms
    for name, v in declared.items():
        assert v.max is not None and (v.min is not None) != (name in NO_MIN), name
        assert (v.min is None or float(v.min) <= float(v.start)) and float(v.start) <= float(v.max), name
        assert bool(v.unit) != (name == "friction_velocity"), name  # rad/s or m/s: the arm mixes joint types
    assert parameters(urdf_fmu(SIX_JOINT_ARM, 3))["friction_velocity"].unit == "rad/s"  # revolute joints only


def test_a_start_position_is_bounded_by_its_joints_limits(urdf_fmu):
    declared = parameters(urdf_fmu(MIXED_ARM, 3))
    limits = {name: (float(declared[name].min), float(declared[name].max), declared[name].unit)
              for name in ("q1_start", "q2_start", "q3_start", "q4_start")}
    assert limits == {"q1_start": (-3.0, 3.0, "rad"), "q2_start": (-0.5, 0.5, "m"), "q3_start": (-2.0, 2.0, "rad"),
                      "q4_start": (-3.0, 3.0, "rad")}  # mixed_arm.urdf's <limit>s, within the FMU's +-100


OUT_OF_RANGE = [("g", 2e3, "g must be <= 1000 (its declared max), got 2000"),
                ("payload_com_y", -2e6, "payload_com_y must be >= -1e+06 (its declared min), got -2e+06"),
                ("friction_velocity", 1e4, "friction_velocity must be <= 1000 (its declared max), got 10000"),
                ("qdot3_start", -1e4, "qdot3_start must be >= -1000 (its declared min), got -10000"),
                ("d4_omega2", 2e6, "d4_omega2 must be <= 1e+06 (its declared max), got 2e+06")]


@pytest.mark.parametrize("fmi_version, fmi_type", [(3, "CoSimulation"), (3, "ModelExchange"), (2, "CoSimulation")])
@pytest.mark.parametrize("name, value, message", OUT_OF_RANGE, ids=[case[0] for case in OUT_OF_RANGE])
def test_fmpy_setting_a_value_out_of_range_is_an_error_naming_the_variable_and_bound(urdf_fmu, fmi_version, fmi_type,
                                                                                    name, value, message, tmp_path):
    messages = []
    with pytest.raises(FMICallException, match="Set(Float64|Real) failed"):
        # an unzipped folder of the test's own: simulate_fmu leaves its temporary one behind when it raises
        simulate_fmu(extract(urdf_fmu(MIXED_ARM, fmi_version), tmp_path / "unzipped"), fmi_type=fmi_type, stop_time=0.01, start_values={name: value},
                     logger=lambda *args: messages.append(args[-1].decode()))
    assert messages == [message]
