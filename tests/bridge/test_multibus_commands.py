"""`sofntsm drive` and `sofntsm control` over a [[buses]] drive file: the drive command serves every
bus's virtual drives around one plant, the control command runs one master per bus on the file's
channels; here both in this process on `virtual` channels (python-can's `virtual` is one process's),
the drive command in a thread: in lockstep the direct loop's trace, in real time in step."""

from __future__ import annotations

import json
import re
import uuid

import numpy as np
import pytest

from sofntsm.cli import EXIT_BAD_INPUT, EXIT_OK, dispatch
from tests.bridge.conftest import SCENARIOS, run_direct
from tests.bridge.test_commands import DriveThread, parse, read_csv
from tests.bridge.test_multibus import over_buses
from tests.bridge.test_multibus_realtime import tolerant

SCENARIO = str(SCENARIOS / "paper.toml")


def on_channels(tmp_path, channels=True):
    """The two-link arm one joint per bus, each bus on a `virtual` channel of this test's own."""
    tag = uuid.uuid4().hex
    path = tolerant(over_buses(tmp_path))
    if channels:
        text = path.read_text()
        for name in ("a", "b"):
            text = text.replace(f'name = "{name}"\n', f'name = "{name}"\nchannel = "virtual:{tag}-{name}"\n')
        path.write_text(text)
    return path


def test_drive_and_control_over_two_buses_in_lockstep_are_the_direct_loop(tmp_path, capsys, paper):
    from bridge.drive_config import load_drive_config

    drives = on_channels(tmp_path)
    drive = DriveThread("--drives", str(drives), "--once", SCENARIO)
    try:
        code = dispatch(parse("control", "--drives", str(drives), "--duration", "0.3", "--rerun", "none",
                              "--out", str(tmp_path / "run"), "--can-log", str(tmp_path / "can.log"), SCENARIO))
    finally:
        drive.thread.join(10.0)  # --once: the drive command ends when every bus's master has ended its session
    out = capsys.readouterr().out
    assert code == EXIT_OK and drive.code == EXIT_OK and not drive.thread.is_alive(), out
    header, rows = read_csv(tmp_path / "run" / "trace.csv")
    expected = run_direct(paper.with_duration(0.3), load_drive_config(drives))
    for name in ("q1", "q2", "qdot1", "qdot2", "tau1", "tau2"):
        signal, joint = name[:-1], int(name[-1]) - 1
        assert np.array_equal(rows[:, header.index(name)], expected.trace[signal][:, joint]), name
    bus = json.loads((tmp_path / "run" / "bus.json").read_text())
    assert list(bus["buses"]) == ["a", "b"] and all(r["periods"] == 300 for r in bus["buses"].values())
    assert re.search(r"^READY drives a: 1 on virtual:\w+-a; b: 2 on virtual:\w+-b$", out, re.M)
    summary = json.loads(next(line for line in out.splitlines() if line.startswith('{"buses"')))
    assert [summary["buses"][name]["syncs"] for name in ("a", "b")] == [300, 300]
    for name, node in (("a", 1), ("b", 2)):  # a CAN log per bus, each of its own node's frames
        log = (tmp_path / f"can-{name}.log").read_text()
        assert f" {0x180 + node:03X}#" in log and f" {0x180 + 3 - node:03X}#" not in log


def test_drive_and_control_over_two_buses_in_real_time(tmp_path, capsys):
    drives = on_channels(tmp_path)
    drive = DriveThread("--drives", str(drives), "--mode", "realtime", "--once", SCENARIO)
    try:
        code = dispatch(parse("control", "--drives", str(drives), "--mode", "realtime", "--duration", "0.3",
                              "--rerun", "none", "--out", str(tmp_path / "run"), SCENARIO))
    finally:
        drive.stop()
    assert code == EXIT_OK and drive.code == EXIT_OK, capsys.readouterr().err
    bus = json.loads((tmp_path / "run" / "bus.json").read_text())
    assert list(bus["buses"]) == ["a", "b"] and set(bus["in_step"]["periods_skipped"]) == {"a", "b"}
    assert all(r["mode"] == "realtime" and r["periods"] >= 300 for r in bus["buses"].values())
    header, rows = read_csv(tmp_path / "run" / "trace.csv")
    assert len(rows) == 300


@pytest.mark.parametrize("command", ["control", "drive"])
def test_the_buses_channels_are_the_files(tmp_path, capsys, command):
    for folder in ("x", "y"):
        (tmp_path / folder).mkdir()
    with_channels, without = on_channels(tmp_path / "x"), on_channels(tmp_path / "y", channels=False)
    cases = [(["--bus", "virtual:x", "--drives", str(with_channels)],
              f"{with_channels}: buses: several buses, each on its channel in the file: leave out --bus"),
             (["--drives", str(without)], f"{without}: buses: a, b: no channel"),
             ([], "--bus INTERFACE:CHANNEL: give the bus shared with the other side")]
    for options, message in cases:
        assert dispatch(parse(command, *options, SCENARIO)) == EXIT_BAD_INPUT
        assert f"sofntsm {command}: {message}" in capsys.readouterr().err
