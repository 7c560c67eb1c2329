"""A drive protocol is a plug-in: one folder (tests/bridge/toy_protocol) and one registry line make
the in-process bus, the load check and the DBC run through it, with no change to the bridge."""

from __future__ import annotations

import numpy as np
import pytest

from bridge import protocols
from bridge.busload import cycle_load
from bridge.drive_config import DriveConfigError, load_drive_config
from bridge.inprocess import InProcessBus
from tests.bridge.conftest import assert_traces_identical, run, run_direct

TOY_FILE = """
description = "toy drives: float32 torque in, float32 position and velocity out"
protocol = "toy"
period_s = 0.001
[bus]
bitrate = 1_000_000
[[joints]]
name = "shoulder"
request_id = 0x101
reply_id = 0x181
[[joints]]
name = "elbow"
request_id = 0x102
reply_id = 0x182
"""


@pytest.fixture
def toy_config(tmp_path):
    protocols.register("toy", "tests.bridge.toy_protocol")
    path = tmp_path / "toy.toml"
    path.write_text(TOY_FILE)
    return load_drive_config(path)


def test_a_registered_protocol_runs_lockstep_identical_to_the_direct_loop_with_its_codec(paper, toy_config):
    scenario = paper.with_duration(0.5)
    assert type(toy_config).__name__ == "ToyConfig" and toy_config.joint_names == ("shoulder", "elbow")
    expected = run_direct(scenario, toy_config)
    with InProcessBus(scenario, toy_config) as setup:
        assert setup.synchronous  # the lockstep bus: the toy drives answer inside the master's send
        actual = run(scenario, setup.master)
    assert actual.trace.length == scenario.n_steps
    assert_traces_identical(expected, actual)
    unquantized = run_direct(scenario, None)  # float32 on the wire is seen: the equality is not vacuous
    assert not np.array_equal(unquantized.trace["q"], actual.trace["q"])


def test_the_protocol_gives_the_load_and_the_dbc(toy_config):
    protocol = protocols.for_config(toy_config)
    load = cycle_load(protocol.cycle_frame_lengths(toy_config), 1e-3, toy_config.bitrate)
    assert load.frames_per_cycle == 4
    db = protocol.database(toy_config)
    assert db.decode_message(0x181, bytes.fromhex("0000803f00000040")) == {"shoulder_position": 1.0,
                                                                           "shoulder_velocity": 2.0}


def test_the_protocol_part_of_the_file_is_the_protocols(tmp_path, toy_config):
    path = tmp_path / "bad.toml"
    path.write_text(TOY_FILE.replace("request_id = 0x102", "node_id = 2"))  # a CiA 402 key in a toy file
    with pytest.raises(DriveConfigError) as error:
        load_drive_config(path)
    assert error.value.key == "joints[1].node_id" and "unknown key" in error.value.problem


def test_an_unknown_protocol_is_one_clear_line():
    with pytest.raises(protocols.UnknownProtocolError, match=r"unknown drive protocol 'profinet' .known: cia402, "):
        protocols.get("profinet")


def test_only_the_protocol_package_imports_the_protocol():
    """The generic bridge, the core and the application reach CiA 402 through the registry only."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    generic = [*root.glob("bridge/*.py"), *root.glob("core/*.py"), *root.glob("sofntsm/*.py")]
    assert len(generic) > 20
    offenders = []
    for path in generic:
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            offenders += [f"{path.relative_to(root)}: {name}" for name in names if name.startswith("bridge.cia402")]
    assert not offenders
