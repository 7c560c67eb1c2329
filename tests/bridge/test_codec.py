"""Scaling and quantization of the codec: units, direction, rounding, saturation, the torque clamp."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bridge.cia402.codec import Cia402Codec
from plant_fmu.plant import PlantFmu
from core.hardware import DirectHardware
from core.measurement import Identity


@pytest.fixture
def codec(config):
    return Cia402Codec(config.joints)  # 100000 counts/rad, 10000 units/(rad/s), 30 and 20 N m rated, elbow -1


def test_positions_and_velocities_to_counts(codec):
    counts, units = codec.state_to_wire([0.2, 2.1], [0.5, -0.1])
    assert counts == [20000, -210000]  # the elbow counts against the joint angle
    assert units == [5000, 1000]


def test_rounding_is_to_nearest_ties_to_even(config):
    codec = Cia402Codec([dataclasses.replace(j, counts_per_rad=2.0) for j in config.joints])
    counts, _ = codec.state_to_wire([1.25, 1.75], [0.0, 0.0])  # 2.5 and -3.5 counts, exactly
    assert counts == [2, -4]
    counts, _ = codec.state_to_wire([1.2500001, 1.7499999], [0.0, 0.0])
    assert counts == [3, -3]


def test_saturation_to_integer32(codec):
    counts, units = codec.state_to_wire([1e6, -1e6], [1e9, 0.0])
    assert counts == [2**31 - 1, 2**31 - 1] and units[0] == 2**31 - 1


def test_decoding_inverts_within_one_count(codec):
    q = np.array([0.123456789, -1.98765])
    q_wire, qdot_wire = codec.quantize_state(q, [0.0, 0.0])
    assert np.max(np.abs(q_wire - q)) <= 0.5e-5
    assert np.array_equal(codec.quantize_state(q_wire, qdot_wire)[0], q_wire)  # idempotent


def test_torque_per_mille_of_rated_joint_torque(codec):
    assert codec.torque_to_wire([1.0, 1.0]) == [33, -50]  # 1000/30 and -1000/20
    assert np.allclose(codec.torque_from_wire([33, -50]), [0.99, 1.0])
    assert codec.torque_to_wire([1e6, -1e6]) == [32767, 32767]  # INTEGER16


def test_clamp_to_max_torque(codec):
    limited, clamped = codec.limit_torque([10500, -2000])
    assert limited == [10000, -2000] and clamped == [True, False]  # the shoulder's 0x6072: 10000 per mille


def test_a_scenario_torque_limit_lowers_max_torque(config):
    codec = Cia402Codec(config.joints, torque_limit_nm=(20.0, 300.0))
    assert codec.max_torque_permille.tolist() == [666, 12500]  # floor(20/30 x 1000); 300 N m is above 250
    assert codec.torque_limit_nm[0] <= 20.0
    with pytest.raises(ValueError, match="3 values for 2 joints"):
        Cia402Codec(config.joints, torque_limit_nm=(1.0, 2.0, 3.0))


def test_direct_hardware_codec_excludes_a_separate_limit(config):
    with PlantFmu() as plant, pytest.raises(ValueError, match="give no torque_limit_nm"):
        DirectHardware(plant, 1e-3, Identity(), np.array([1.0, 1.0]), codec=Cia402Codec(config.joints))


def test_direct_hardware_applies_the_quantized_clamped_torque(config):
    joints = tuple(dataclasses.replace(j, max_torque_permille=100) for j in config.joints)  # 3 and 2 N m
    with PlantFmu() as plant:
        hardware = DirectHardware(plant, 1e-3, Identity(), codec=Cia402Codec(joints))
        hardware.start(0.0)
        hardware.write(np.array([10.0, 1.01]))
        applied = hardware._applied
    assert np.allclose(applied, [3.0, 1.0]) and hardware.clamped_commands == 1
