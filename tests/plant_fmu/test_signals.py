"""The joint signals found in a model description (plant_fmu.signals): on both built FMUs, and on
hand-written model descriptions of other arms, without instantiating an FMU."""

import pytest
from fmpy import read_model_description

from plant_fmu.errors import PlantError
from plant_fmu.signals import discover_signals
from plant_fmu.variables import read_variables


def test_both_built_fmus_give_two_joints_with_their_value_references_and_units(any_fmu):
    _, path = any_fmu
    signals = discover_signals(read_model_description(path))
    declared = {v.name: v for v in read_variables()}  # variables.def, where the C enum comes from
    assert signals.n_joints == 2
    by_name = {s.name: s for s in signals.inputs + signals.outputs}
    for name in ("tau", "tau_ext", "q", "qdot", "qddot", "tau_d"):
        assert by_name[name].value_references == (declared[f"{name}1"].value_reference,
                                                  declared[f"{name}2"].value_reference)
        assert by_name[name].size == 2
        assert signals.units[name] == declared[f"{name}1"].unit
    assert signals.extras == ("m2_actual",)
    assert by_name["m2_actual"].value_references == (declared["m2_actual"].value_reference,)
    assert signals.units["m2_actual"] == "kg"


def _fmi3(tmp_path, variables: str):
    path = tmp_path / "modelDescription.xml"
    path.write_text(f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="arm" instantiationToken="{{00000000-0000-0000-0000-000000000000}}">
  <CoSimulation modelIdentifier="arm"/>
  <UnitDefinitions><Unit name="rad"/><Unit name="N.m"/></UnitDefinitions>
  <TypeDefinitions><Float64Type name="Angle" unit="rad"/></TypeDefinitions>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
{variables}
  </ModelVariables>
  <ModelStructure/>
</fmiModelDescription>
""")
    return read_model_description(tmp_path, validate=False)  # a folder holding modelDescription.xml


def _scalars(n: int, skip: str = "", first_vr: int = 10) -> str:
    rows, vr = [], first_vr
    for name, causality in (("tau", "input"), ("tau_ext", "input"), ("q", "output"), ("qdot", "output"),
                            ("qddot", "output"), ("tau_d", "output")):
        for j in range(1, n + 1):
            if f"{name}{j}" == skip:
                continue
            kind = 'declaredType="Angle"' if name == "q" else 'unit="N.m"' if name.startswith("tau") else ""
            start = ' start="0"' if causality == "input" else ""
            rows.append(f'    <Float64 name="{name}{j}" valueReference="{vr}" causality="{causality}" '
                        f'variability="continuous"{start} {kind}/>')
            vr += 1
    return "\n".join(rows)


def test_three_scalar_joints_in_value_reference_order(tmp_path):
    extra = '    <Float64 name="payload" valueReference="99" causality="output" variability="continuous" unit="kg"/>'
    signals = discover_signals(_fmi3(tmp_path, _scalars(3) + "\n" + extra))
    assert signals.n_joints == 3
    tau, tau_ext = signals.inputs
    q = signals.outputs[0]
    assert tau.value_references == (10, 11, 12) and tau_ext.value_references == (13, 14, 15)
    assert q.value_references == (16, 17, 18)
    assert signals.units["q"] == "rad"  # from the declared type
    assert signals.units["tau_ext"] == "N.m"
    assert signals.extras == ("payload",) and signals.units["payload"] == "kg"


@pytest.mark.parametrize("skip", ["tau_ext3", "qddot2", "tau_d1"])
def test_a_missing_joint_variable_is_one_error_naming_it(tmp_path, skip):
    with pytest.raises(PlantError, match=rf"no (in|out)put {skip}\b"):
        discover_signals(_fmi3(tmp_path, _scalars(3, skip=skip)))


def test_no_joint_positions_at_all(tmp_path):
    with pytest.raises(PlantError, match=r"no output q1 \(nor an array q\)"):
        discover_signals(_fmi3(tmp_path, _scalars(0)))


def test_a_joint_beyond_the_count_q_gives(tmp_path):
    extra = '    <Float64 name="tau4" valueReference="98" causality="input" variability="continuous" start="0"/>'
    with pytest.raises(PlantError, match="tau4 is beyond the 3 joints"):
        discover_signals(_fmi3(tmp_path, _scalars(3) + "\n" + extra))


def test_a_signal_of_the_wrong_causality(tmp_path):
    text = _scalars(2).replace('name="tau_d2" valueReference="21" causality="output"',
                               'name="tau_d2" valueReference="21" causality="input" start="0"')
    with pytest.raises(PlantError, match="tau_d2 is an input, not an output"):
        discover_signals(_fmi3(tmp_path, text))


def _arrays(size_attribute: str) -> str:
    rows = ['    <UInt64 name="n" valueReference="1" causality="structuralParameter" variability="fixed" start="6"/>']
    for vr, (name, causality) in enumerate((("tau", "input"), ("tau_ext", "input"), ("q", "output"),
                                            ("qdot", "output"), ("qddot", "output"), ("tau_d", "output")), start=2):
        start = ' start="0"' if causality == "input" else ""
        rows.append(f'    <Float64 name="{name}" valueReference="{vr}" causality="{causality}" '
                    f'variability="continuous"{start} unit="N.m"><Dimension {size_attribute}/></Float64>')
    return "\n".join(rows)


@pytest.mark.parametrize("size_attribute", ['valueReference="1"', 'start="6"'],
                         ids=["structural parameter", "fixed size"])
def test_fmi3_arrays_sized_by_a_structural_parameter_or_a_start(tmp_path, size_attribute):
    signals = discover_signals(_fmi3(tmp_path, _arrays(size_attribute)))
    assert signals.n_joints == 6
    assert [(s.name, s.value_references, s.size) for s in signals.inputs] == [("tau", (2,), 6), ("tau_ext", (3,), 6)]
    assert [s.value_references for s in signals.outputs] == [(4,), (5,), (6,), (7,)]
    assert signals.extras == ()


def test_an_array_of_another_size_than_q(tmp_path):
    text = _arrays('valueReference="1"').replace(
        'name="qddot" valueReference="6" causality="output" variability="continuous" unit="N.m"><Dimension valueReference="1"/>',
        'name="qddot" valueReference="6" causality="output" variability="continuous" unit="N.m"><Dimension start="5"/>')
    with pytest.raises(PlantError, match=r"array qddot has 5 values, not one per joint \(6\)"):
        discover_signals(_fmi3(tmp_path, text))
