"""Option validation names the field; the registry builds every controller."""

import dataclasses
import typing

import numpy as np
import pytest

from arm_simulation import PaperReference
from controller.boukattaya import BoukattayaOptions
from controller.computed_torque import ComputedTorqueOptions
from controller.mobayen import MobayenOptions
from controller.registry import CONTROLLERS, make_controller
from controller.sofntsm import Sofntsm, SofntsmOptions
from controller.two_link import TwoLinkArm


@pytest.mark.parametrize("p, q, field", [
    (6, 3, "p"),  # even
    (5, 4, "q"),  # even
    (-5, 3, "p"),  # negative
    (5.0, 3, "p"),  # not an integer
    (5, 1, "q/p"),  # 1/5 < 1/2
    (3, 5, "q/p"),  # > 1
    (3, 3, "q/p"),  # = 1
])
def test_bad_exponent(p, q, field):
    with pytest.raises(ValueError, match=field):
        SofntsmOptions(p=p, q=q)


@pytest.mark.parametrize("field", ["k1", "k2", "alpha", "beta"])
def test_gain_of_wrong_length_is_named(field):
    options = SofntsmOptions(**{field: (3.0, 3.0, 3.0)})
    with pytest.raises(ValueError, match=f"{field} has 3 entries, the model has 2 joints"):
        Sofntsm(TwoLinkArm.paper_nominal(), PaperReference(), options)


@pytest.mark.parametrize("field, value", [
    ("k1", (3.0, -1.0)), ("beta", (0.0, 50.0)), ("mu", 0.0), ("epsilon", -0.1),
    ("torque_limit", (10.0, 0.0)), ("v_hat_max", 0.0), ("levant_lipschitz", -1.0),
    ("acceleration_filter_time_constant_s", -0.001), ("initial_torque", "hold"),
    ("acceleration_estimator", "exact"), ("alpha", "55"),
])
def test_bad_sofntsm_value_is_named(field, value):
    with pytest.raises(ValueError, match=field):
        SofntsmOptions(**{field: value})


def test_torque_limit_length_is_checked_with_the_model():
    with pytest.raises(ValueError, match="torque_limit has 1 entries"):
        Sofntsm(TwoLinkArm.paper_nominal(), PaperReference(), SofntsmOptions(torque_limit=(5.0,)))


def test_lists_from_toml_become_tuples():
    options = SofntsmOptions(k1=[3, 4], torque_limit=[10, 20])
    assert options.k1 == (3.0, 4.0) and options.torque_limit == (10.0, 20.0)
    hash(options)  # still a usable frozen value


@pytest.mark.parametrize("make_options, field", [
    (lambda: BoukattayaOptions(eta2=2.0), "eta2"),
    (lambda: BoukattayaOptions(eta1=1.5), "eta1"),
    (lambda: BoukattayaOptions(k=-50.0), "k"),
    (lambda: BoukattayaOptions(a1_hat_initial=-1.0), "a1_hat_initial"),
    (lambda: MobayenOptions(sliding="matrix"), "sliding"),
    (lambda: MobayenOptions(H=(1.3, -1.2)), "H"),
    (lambda: MobayenOptions(upsilon=0.0), "upsilon"),
    (lambda: ComputedTorqueOptions(kd=(20.0, 0.0)), "kd"),
])
def test_bad_baseline_value_is_named(make_options, field):
    with pytest.raises(ValueError, match=field):
        make_options()


@pytest.mark.parametrize("name, options, field", [
    ("mobayen", MobayenOptions(H=(1.3,)), "H"),
    ("computed_torque", ComputedTorqueOptions(kp=(100.0,)), "kp"),
    ("boukattaya", BoukattayaOptions(torque_limit=(1.0, 2.0, 3.0)), "torque_limit"),
])
def test_baseline_lengths_are_checked_with_the_model(name, options, field):
    with pytest.raises(ValueError, match=field):
        make_controller(name, TwoLinkArm.paper_nominal(), PaperReference(), options)


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_registry_builds_each_controller_with_defaults(name):
    controller = make_controller(name, TwoLinkArm.paper_nominal(), PaperReference())
    assert isinstance(controller, CONTROLLERS[name].controller)
    assert controller.n_joints == 2 and controller.period_s == 1e-3
    q0, qdot0 = np.array([0.2, 2.1]), np.array([0.0, -0.1])
    controller.reset(0.0, q0, qdot0)
    tau = controller.step(0.0, q0, qdot0)
    assert tau.shape == (2,) and np.all(np.isfinite(tau))
    signals = controller.signals()
    assert "tau" not in signals  # the torque step returns is the loop's to record (core.loop: no clash)
    assert all(np.all(np.isfinite(value)) for value in signals.values())


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_option_fields_have_loader_friendly_types(name):
    """A scenario loader builds options from TOML by field name and type: only float,
    int, bool, str, Literal of str and tuple[float, ...]."""
    options_type = CONTROLLERS[name].options
    hints = typing.get_type_hints(options_type)
    for field in dataclasses.fields(options_type):
        hint = hints[field.name]
        literal_of_str = typing.get_origin(hint) is typing.Literal and all(
            isinstance(choice, str) for choice in typing.get_args(hint))
        assert hint in (float, int, bool, str, tuple[float, ...]) or literal_of_str, field.name
        assert field.default is not dataclasses.MISSING, f"{field.name} has no default"


def test_registry_rejects_unknown_name_and_wrong_options():
    with pytest.raises(ValueError, match="unknown controller 'pid'"):
        make_controller("pid", TwoLinkArm.paper_nominal(), PaperReference())
    with pytest.raises(TypeError, match="SofntsmOptions"):
        make_controller("sofntsm", TwoLinkArm.paper_nominal(), PaperReference(), MobayenOptions())


def test_reference_and_model_must_agree_on_joints():
    class ThreeJoints:
        n_joints = 3

    with pytest.raises(ValueError, match="3 joints"):
        make_controller("computed_torque", TwoLinkArm.paper_nominal(), ThreeJoints())
