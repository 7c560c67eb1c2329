"""Bus load: the worst-case frame bits, the load of a CiA 402 cycle, its refusal, and what a run measured."""

from __future__ import annotations

import dataclasses

import pytest

from bridge.busload import BusLoadError, frame_bits
from bridge.inprocess import InProcessBus
from bridge.cia402.master import Cia402Master
from tests.bridge.conftest import run


def test_frame_bits_are_the_worst_case_of_can_facts():
    # CAN-FACTS.md: 8 data bytes, 11-bit id: 111 bits before stuffing, about 135 at worst
    assert frame_bits(8) == 135
    assert frame_bits(0) == 47 + 8  # SYNC: 34 stuffable bits, up to 8 stuff bits
    assert frame_bits(8, extended_id=True) > frame_bits(8)
    with pytest.raises(ValueError):
        frame_bits(9)


def test_two_joints_at_1_khz_fit_1_mbit(config, paper):
    with InProcessBus(paper, config) as setup:
        load = setup.master.cycle_load
    # SYNC (1 byte: its counter) + 2 x (TPDO1 8 bytes + TPDO2 4 bytes + RPDO1 4 bytes) per 1 ms
    assert load.frames_per_cycle == 7 and load.frames_per_s == 7000
    assert load.bits_per_cycle == 65 + 2 * (135 + 95 + 95)
    assert load.percent == pytest.approx(71.5)


def test_a_load_the_bitrate_cannot_carry_is_refused(config, paper):
    slow = dataclasses.replace(config, bitrate=500_000)
    with pytest.raises(BusLoadError) as error:
        Cia402Master(None, slow, paper.period_s)
    message = str(error.value)
    assert message.startswith(f"{config.path}: bus.max_load_percent: 7 frames per 1 ms period need 715 bits (worst-case bit stuffing), "
                              "143 % of 500 kbit/s, over the 100 % allowed")
    assert "use a period of at least 1.430 ms" in message
    three = dataclasses.replace(config, joints=config.joints + (dataclasses.replace(config.joints[0], node_id=3),))
    with pytest.raises(BusLoadError, match="10 frames per 1 ms period need 1040 bits"):
        Cia402Master(None, three, paper.period_s)
    Cia402Master(None, three, 0.002)  # at 2 ms it fits


def test_a_run_reports_the_load_it_put_on_the_bus(config, paper):
    scenario = paper.with_duration(0.2)
    with InProcessBus(scenario, config) as setup:
        run(scenario, setup.master)
        report = setup.master.report()
    measured = report["measured_load"]
    # 7 frames per period, plus the drives' heartbeats (2 x 10/s of wall clock, a few here)
    assert measured["per"] == "simulated second"
    assert 7000 <= measured["frames_per_s"] < 7000 * 1.02
    assert 71.5 - 1e-9 <= measured["percent_worst_case"] < 73  # 715 bits a period at least (float sums)
