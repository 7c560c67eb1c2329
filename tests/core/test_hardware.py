"""DirectHardware takes its joint count from the plant; its diagnostics and events are the plant's,
by the helpers the virtual drives use too."""

from types import SimpleNamespace

import numpy as np
import pytest

from core.events import Event
from core.hardware import DirectHardware, plant_diagnostics, plant_events
from core.measurement import measurement_from_spec
from plant_fmu.plant import PlantFmu, PlantMessage, PlantState


class ThreeJointPlant:
    """A stand-in plant of three joints: q moves by the torque, one extra output."""
    n_joints = 3

    def __init__(self):
        self.messages = []

    def reset(self, t0):
        self.q = np.zeros(3)
        return self._state(t0)

    def _state(self, t):
        return PlantState(t, self.q.copy(), np.zeros(3), np.zeros(3), np.full(3, 0.5), {"payload_kg": 4.0})

    def step(self, t, dt, tau):
        self.q = self.q + np.asarray(tau) * dt
        if t == 0.0:
            self.messages.append(PlantMessage(t + dt, "info", "logEvents", "t = 0.001 s: gripper closed"))
        return self._state(t + dt)

    def take_messages(self):
        taken, self.messages = self.messages, []
        return taken


def test_direct_hardware_has_the_plants_joint_count_and_generic_diagnostics():
    hardware = DirectHardware(ThreeJointPlant(), 1e-3, measurement_from_spec({}, 3))
    assert hardware.n_joints == 3
    hardware.start(0.0)
    hardware.write(np.array([1.0, 2.0, 3.0]))
    assert hardware.read().q.shape == (3,)
    diagnostics = hardware.diagnostics()
    assert sorted(diagnostics) == ["payload_kg", "q_true", "qddot_true", "qdot_true", "tau_d"]
    np.testing.assert_allclose(diagnostics["q_true"], [1e-3, 2e-3, 3e-3])
    assert diagnostics["payload_kg"] == 4.0
    assert hardware.events() == [Event(1e-3, "gripper closed", "info")]
    assert hardware.events() == []  # since the last call


def test_the_two_link_fmus_extra_is_m2_actual(fmu3):
    with PlantFmu(fmu3) as plant:
        diagnostics = plant_diagnostics(plant.reset())
    assert sorted(diagnostics) == ["m2_actual", "q_true", "qddot_true", "qdot_true", "tau_d"]
    assert diagnostics["m2_actual"] == 1.5


def test_plant_events_keep_severity_and_drop_only_a_leading_time():
    messages = [PlantMessage(2.0, "info", "logEvents", "t = 2 s: load change, m2 = 2 kg"),
                PlantMessage(3.0, "warning", "logStatusWarning", "clipped at t = 3 s: ok")]
    assert plant_events(messages) == [Event(2.0, "load change, m2 = 2 kg", "info"),
                                      Event(3.0, "clipped at t = 3 s: ok", "warning")]


@pytest.mark.parametrize("actuation", ["immediate", "next_period"])
def test_applied_is_the_clamped_command_the_plant_is_stepped_with(actuation):
    """applied(): what the plant integrates over the period just written, after the torque limit, and
    with next_period actuation the period before's command (zero first)."""
    plant = ThreeJointPlant()
    hardware = DirectHardware(plant, 1e-3, measurement_from_spec({}, 3), np.array([1.0, 1.0, 1.0]), actuation)
    hardware.start(0.0)
    commands = [np.array([0.5, 2.0, -3.0]), np.array([0.25, -0.5, 0.75])]
    applied = []
    for tau in commands:
        before = plant.q.copy()
        hardware.write(tau)
        applied.append(hardware.applied().copy())
        np.testing.assert_allclose((plant.q - before) / 1e-3, applied[-1])  # what the plant was stepped with
    clamped = [np.array([0.5, 1.0, -1.0]), commands[1]]
    expected = clamped if actuation == "immediate" else [np.zeros(3), clamped[0]]
    np.testing.assert_array_equal(applied, expected)
    assert hardware.clamped_commands == 1
