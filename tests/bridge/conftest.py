"""Shared set-up of the in-process bridge tests: the paper scenario, drive configurations with test
timings, the direct loop with the codec, and a bus that loses chosen frames."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import can
import numpy as np
import pytest

from bridge import protocols
from bridge.drive_config import DriveConfig, load_drive_config
from core.hardware import DirectHardware
from core.plant_setup import configure_plant
from core.loop import GridReference, RunResult, run_loop
from sofntsm.run import make_controller
from core.scenario import Scenario, load_scenario

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


@pytest.fixture(scope="session")
def paper() -> Scenario:
    return load_scenario(SCENARIOS / "paper.toml")


@pytest.fixture(scope="session")
def paper_noise() -> Scenario:
    return load_scenario(SCENARIOS / "paper_noise.toml")


@pytest.fixture(scope="session")
def config() -> DriveConfig:
    return load_drive_config()


def with_timing(config: DriveConfig, **timing) -> DriveConfig:
    return dataclasses.replace(config, timing=dataclasses.replace(config.timing, **timing))


def run(scenario: Scenario, hardware, on_step=None, controller: str | None = None) -> RunResult:
    """The scenario's controller (or another) through run_loop on the given hardware."""
    reference = GridReference(scenario.reference, 0.0, scenario.period_s, scenario.n_steps)
    ctl = make_controller(scenario, controller or scenario.controller, reference)
    return run_loop(ctl, hardware, reference, scenario.period_s, scenario.n_steps, on_step=on_step)


def run_direct(scenario: Scenario, config: DriveConfig | None, controller: str | None = None) -> RunResult:
    """The direct loop; with a drive configuration, quantized by its codec as the bus quantizes."""
    with scenario.plant.open() as plant:
        configure_plant(plant, scenario)
        if config is None:
            limit = np.array(scenario.torque_limit_nm) if scenario.torque_limit_nm else None
            hardware = DirectHardware(plant, scenario.period_s, scenario.measurement(), limit, scenario.actuation)
        else:
            codec = protocols.for_config(config).codec(config, scenario.torque_limit_nm)
            hardware = DirectHardware(plant, scenario.period_s, scenario.measurement(), None, scenario.actuation,
                                      codec=codec)
        result = run(scenario, hardware, controller=controller)
        result.clamped_commands = hardware.clamped_commands
        return result


class LossyBus:
    """A python-can bus whose send() drops the frames drop(msg, n) says to (n: frames of that id sent
    so far); everything else is the wrapped bus's."""

    def __init__(self, bus: can.BusABC, drop):
        self._bus, self._drop, self._sent, self.dropped = bus, drop, {}, 0

    def send(self, msg: can.Message, timeout=None) -> None:
        n = self._sent.get(msg.arbitration_id, 0)
        self._sent[msg.arbitration_id] = n + 1
        if self._drop(msg, n):
            self.dropped += 1
            return
        self._bus.send(msg, timeout)

    def __getattr__(self, name):
        return getattr(self._bus, name)


def assert_traces_identical(expected: RunResult, actual: RunResult) -> None:
    assert actual.safe_stop is None and expected.safe_stop is None
    assert actual.trace.names() == expected.trace.names()
    assert actual.trace.length == expected.trace.length
    different = [name for name in expected.trace.names()
                 if not np.array_equal(expected.trace[name], actual.trace[name])]
    assert not different, f"signals that differ: {different}"
