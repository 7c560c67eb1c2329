"""PlantFmu.step checks each FMI call's status on its own: a warning lets the call's result stand
and keeps the FMU's message; anything worse is a PlantError."""

import numpy as np
import pytest

from plant_fmu.plant import FMI_WARNING, PlantError, PlantFmu

TAU = (3.0, -1.0)


def _returning(status, real, log=None):
    """The real ctypes call, then `status` as its result (and a message logged as the FMU would)."""
    def call(*args):
        real(*args)
        if log is not None:
            log()
        return status
    return call


@pytest.fixture
def plants(any_fmu):
    _, path = any_fmu
    with PlantFmu(path) as reference, PlantFmu(path) as plant:
        reference.reset()
        plant.reset()
        yield reference, plant


@pytest.mark.parametrize("call", ["_c_set", "_c_do_step", "_c_get"])
def test_a_warning_lets_the_call_stand_and_the_step_go_on(plants, call):
    reference, plant = plants
    setattr(plant, call, _returning(FMI_WARNING, getattr(plant, call)))
    for k in range(3):
        expected = reference.step(k * 1e-3, 1e-3, TAU)
        state = plant.step(k * 1e-3, 1e-3, TAU)
        assert state.t == expected.t
        np.testing.assert_array_equal(state.q, expected.q)  # the step ran with the torques set
        np.testing.assert_array_equal(state.qdot, expected.qdot)
    assert not np.array_equal(state.q, plant.reset().q)  # the state moved on


def test_a_warning_without_a_message_is_kept_as_one(plants):
    _, plant = plants
    plant._c_set = _returning(FMI_WARNING, plant._c_set)
    plant.step(0.0, 1e-3, TAU)
    messages = plant.take_messages()
    assert [(m.severity, m.t_s) for m in messages] == [("warning", 1e-3)]
    assert "setting the torques at t = 0.0 s" in messages[0].text
    assert plant.take_messages() == []


def test_the_fmus_own_warning_message_is_kept(plants):
    _, plant = plants
    plant._c_do_step = _returning(FMI_WARNING, plant._c_do_step,
                                  log=lambda: plant._logged(FMI_WARNING, b"logStatusWarning", b"step size clipped"))
    plant.step(0.0, 1e-3, TAU)
    assert [(m.severity, m.category, m.text) for m in plant.take_messages()] == \
        [("warning", "logStatusWarning", "step size clipped")]


@pytest.mark.parametrize("call", ["_c_set", "_c_do_step", "_c_get"])
@pytest.mark.parametrize("status", [2, 3])  # Discard, Error
def test_worse_than_a_warning_raises(plants, call, status):
    _, plant = plants
    setattr(plant, call, _returning(status, getattr(plant, call),
                                    log=lambda: plant._logged(status, b"logStatusError", b"it broke")))
    with pytest.raises(PlantError, match=r"t = 0\.0.* s.*: it broke"):
        plant.step(0.0, 1e-3, TAU)


def test_the_load_change_is_logged_with_the_time_of_its_step(any_fmu):
    _, path = any_fmu
    with PlantFmu(path) as plant:
        plant.set_parameters({"load_change": True, "t_load": 0.0105})
        plant.reset()
        for k in range(20):
            plant.step(k * 1e-3, 1e-3, TAU)
            if k == 9:
                assert plant.take_messages() == []
        messages = plant.take_messages()
    assert len(messages) == 1
    assert messages[0].t_s == pytest.approx(0.011) and messages[0].severity == "info"
    assert messages[0].category == "logEvents" and "load change, m2 = 2 kg" in messages[0].text
