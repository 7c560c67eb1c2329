"""`sofntsm drive` and `sofntsm control` with the ODrive drive file, both in this process on one
`virtual` channel (tests/vcan/test_odrive_vcan.py runs them as two processes)."""

from __future__ import annotations

import json
import uuid

import numpy as np

from sofntsm.cli import EXIT_OK, EXIT_SAFE_STOP, dispatch
from tests.bridge.conftest import SCENARIOS, run_direct
from tests.bridge.odrive.conftest import ODRIVE_FILE
from tests.bridge.test_commands import DriveThread, parse, read_csv


def test_drive_and_control_with_the_odrive_file_run_as_the_direct_loop(tmp_path, capsys, odrive, paper):
    bus, scenario_file = f"virtual:odrive-{uuid.uuid4().hex}", str(SCENARIOS / "paper.toml")
    drive = DriveThread("--bus", bus, "--once", "--drives", str(ODRIVE_FILE), scenario_file)
    try:
        code = dispatch(parse("control", "--bus", bus, "--duration", "0.3", "--drives", str(ODRIVE_FILE),
                              "--out", str(tmp_path / "run"), "--rerun", "none", scenario_file))
    finally:
        drive.thread.join(10.0)  # --once: the drive command ends with the master's session
    out = capsys.readouterr().out
    assert code == EXIT_OK and drive.code == EXIT_OK and not drive.thread.is_alive()
    assert "READY drives 1, 2 on " in out
    header, rows = read_csv(tmp_path / "run" / "trace.csv")
    expected = run_direct(paper.with_duration(0.3), odrive)
    for name in ("q1", "q2", "qdot1", "qdot2", "tau1", "tau2"):
        signal, joint = name[:-1], int(name[-1]) - 1
        assert np.array_equal(rows[:, header.index(name)], expected.trace[signal][:, joint]), name
    summary = json.loads(next(line for line in out.splitlines() if line.startswith('{"periods"')))
    assert summary["periods"] == 299 and summary["replies_sent"] == 600 and summary["faults"] == []
    assert summary["ignored_frames"] == {k: 0 for k in summary["ignored_frames"]}


def test_a_drive_that_loses_its_master_faults_on_its_watchdog(tmp_path, capsys, odrive):
    """The control side gone mid-run (its process killed, say): the axes' watchdogs take them to
    IDLE with WATCHDOG_TIMER_EXPIRED, and `sofntsm drive` ends with the safe-stop code."""
    from bridge.bus import BusSpec, open_bus
    from bridge.odrive.master import OdriveMaster

    bus = f"virtual:odrive-{uuid.uuid4().hex}"
    config = tmp_path / "drives.toml"
    config.write_text(ODRIVE_FILE.read_text().replace("watchdog_timeout_ms = 1000", "watchdog_timeout_ms = 50"))
    drive = DriveThread("--bus", bus, "--drives", str(config), "--idle-timeout", "0.5", str(SCENARIOS / "paper.toml"))
    master_bus = open_bus(BusSpec.parse(bus))
    try:
        from bridge.drive_config import load_drive_config

        master = OdriveMaster(master_bus, load_drive_config(config), 1e-3)
        master.start(0.0)
        for _ in range(20):
            master.read()
            master.write(np.zeros(2))
        # the master goes silent without stop(): no IDLE sent
    finally:
        master_bus.shutdown()
    drive.thread.join(10.0)
    out = capsys.readouterr().out
    assert drive.code == EXIT_SAFE_STOP
    summary = json.loads(next(line for line in out.splitlines() if line.startswith('{"periods"')))
    assert [f["error"] for f in summary["faults"]] == [0x01000000] * 2
