"""The six-joint arm (scenarios/six_joint.toml) over CAN at 1 kHz: in lockstep over three classic buses,
over two with the statusword event-driven ([pdo] status = "on_change": 78 % of each bus at worst)
and over one CAN FD bus, each the direct loop's trace with the same codec; on two classic buses
with the statusword on every SYNC the load check refuses it (three CiA 402 drives need 104 % of a
1 Mbit/s bus at worst-case stuffing)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from bridge.busload import BusLoadError
from bridge.cia402.config import PdoMapping
from bridge.drive_config import load_drive_config
from bridge.multibus_inprocess import MultiBusInProcess
from core.scenario import load_scenario
from tests.bridge.conftest import assert_traces_identical, run, run_direct

ROOT = Path(__file__).resolve().parents[2]
DRIVES = ROOT / "bridge" / "drives"


@pytest.fixture(scope="module")
def six_joint():
    return load_scenario(ROOT / "scenarios" / "six_joint.toml").with_duration(0.5)


@pytest.mark.parametrize("drive_file", ["virtual_six_joint_three_buses.toml", "virtual_six_joint_two_buses.toml",
                                        "virtual_six_joint_fd.toml"])
def test_the_six_joint_arm_over_can_is_the_direct_loop_with_the_same_codec(six_joint, drive_file):
    config = load_drive_config(DRIVES / drive_file)
    expected = run_direct(six_joint, config)
    with MultiBusInProcess(six_joint, config) as setup:
        actual = run(six_joint, setup.master)
    assert actual.safe_stop is None and actual.trace.length == six_joint.n_steps == 500
    assert actual.trace["q"].shape == (500, 6)
    assert_traces_identical(expected, actual)


def test_two_classic_buses_at_1_khz_with_the_statusword_on_every_sync_are_refused_by_the_load_check(six_joint):
    two = load_drive_config(DRIVES / "virtual_six_joint_two_buses.toml")
    assert two.pdo.on_change
    with pytest.raises(BusLoadError, match=r"buses\[0\]\.max_load_percent: bus arm: 10 frames per 1 ms period need "
                                           r"1040 bits .* 104 %"):
        with MultiBusInProcess(six_joint, dataclasses.replace(two, pdo=PdoMapping())):
            pass
