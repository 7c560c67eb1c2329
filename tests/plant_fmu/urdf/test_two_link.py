"""The FMU built from controller/models/two_link_paper.urdf is the hand-written two-link FMU: the same
run (a feedback torque, the paper's disturbances with an offset, a load change between two
communication points) gives the same joint angles to 1e-9 rad, in FMI 3 and FMI 2."""

import numpy as np
import pytest

from plant_fmu.build import build_fmu
from plant_fmu.plant import PlantFmu
from plant_fmu.urdf.urdf_reader import read_urdf
from tests.plant_fmu.arm_ode import PAPER_DISTURBANCE
from tests.plant_fmu.urdf.conftest import TWO_LINK_URDF

DT, DURATION = 1e-3, 5.0  # s
T_LOAD, M2_LOAD = 2.0005, 2.0  # s (half a period after a communication point), kg
OFFSETS = (0.3, -0.2)  # N m


def shared_parameters() -> dict[str, float | bool]:
    values: dict[str, float | bool] = dict(q1_start=0.2, q2_start=2.1, qdot1_start=0.0, qdot2_start=-0.1,
                                           load_change=True, t_load=T_LOAD)
    for j, joint in enumerate(PAPER_DISTURBANCE, start=1):
        values[f"d{j}_offset"] = OFFSETS[j - 1]
        for k, (a, w, phi) in enumerate(joint, start=1):
            values.update({f"d{j}_amp{k}": a, f"d{j}_omega{k}": w, f"d{j}_phase{k}": phi})
    return values


def hand_written_parameters() -> dict[str, float]:
    """The hand-written FMU's arm set to the URDF's: masses at the link tips, rotor inertias."""
    arm = read_urdf(TWO_LINK_URDF)
    link1, link2 = arm.joints
    return dict(m1=link1.mass, m2=link2.mass, l1=link2.origin[0], l2=link2.com[0], J1=link1.armature,
                J2=link2.armature, g=9.81, m2_load=M2_LOAD)


def urdf_parameters() -> dict[str, float]:
    """The load change as a payload at the tip of link 2 making its mass M2_LOAD."""
    link2 = read_urdf(TWO_LINK_URDF).joints[1]
    return dict(payload_mass=M2_LOAD - link2.mass, payload_com_x=link2.com[0], payload_com_y=0.0, payload_com_z=0.0)


def run(plant: PlantFmu) -> tuple[np.ndarray, list[str]]:
    """Joint angles over a run under a PD torque towards a moving target, and the plant's events."""
    state = plant.reset()
    angles = [state.q]
    for k in range(round(DURATION / DT)):
        t = k * DT
        target = np.array([0.5 * np.sin(t), 1.0 + 0.3 * np.cos(2 * t)])
        tau = 80.0 * (target - state.q) - 15.0 * state.qdot
        state = plant.step(t, DT, tau)
        angles.append(state.q)
    return np.array(angles), [m.text for m in plant.take_messages() if m.category == "logEvents"]


@pytest.mark.parametrize("version", [3, 2])
def test_urdf_fmu_reproduces_the_hand_written_fmu(version, urdf_fmu):
    # one after the other: FMPy's FMI 2 logger proxy delivers the messages of the last instance made only
    with PlantFmu(build_fmu(version)) as hand_written:
        hand_written.set_parameters(shared_parameters() | hand_written_parameters())
        expected, expected_events = run(hand_written)
    with PlantFmu(urdf_fmu(TWO_LINK_URDF, version)) as from_urdf:
        from_urdf.set_parameters(shared_parameters() | urdf_parameters())
        got, events = run(from_urdf)
    assert len(expected_events) == len(events) == 1 and f"t = {T_LOAD:g} s" in events[0]
    assert np.max(np.abs(got - expected)) <= 1e-9
    assert np.ptp(expected[:, 1]) > 0.1  # rad: the arm moved


def test_without_the_payload_the_runs_differ(urdf_fmu):
    """The comparison can tell: the URDF arm without its payload is not the hand-written one with its load."""
    with PlantFmu(build_fmu(3)) as hand_written, PlantFmu(urdf_fmu(TWO_LINK_URDF, 3)) as from_urdf:
        hand_written.set_parameters(shared_parameters() | hand_written_parameters())
        from_urdf.set_parameters(shared_parameters() | urdf_parameters() | {"payload_mass": 0.0})
        expected, _ = run(hand_written)
        got, _ = run(from_urdf)
    assert np.max(np.abs(got - expected)) > 1e-6
