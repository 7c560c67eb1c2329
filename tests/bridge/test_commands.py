"""`sofntsm drive` and `sofntsm control` (sofntsm.bus_commands), here both in this process on one
`virtual` channel, the drive command in a thread (tests/vcan runs them as two processes)."""

from __future__ import annotations

import argparse
import csv
import json
import threading
import time
import uuid

import numpy as np
import pytest

from sofntsm.cli import EXIT_BAD_INPUT, EXIT_OK, EXIT_SAFE_STOP, build_parser, dispatch
from tests.bridge.conftest import SCENARIOS, run_direct


def parse(*argv: str) -> argparse.Namespace:
    return build_parser().parse_args(argv)


class DriveThread:
    """`sofntsm drive` in a thread; stop() ends it as SIGTERM would end the process."""

    def __init__(self, *argv: str):
        self.args = parse("drive", *argv)
        self.stop_event = threading.Event()
        self.code = None
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        self.code = dispatch(self.args, stop=self.stop_event)

    def stop(self, timeout=10.0):
        self.stop_event.set()
        self.thread.join(timeout)


def read_csv(path):
    with open(path) as file:
        rows = list(csv.reader(file))
    return rows[0], np.array(rows[1:], dtype=float)


@pytest.fixture
def bus():
    return f"virtual:cmd-{uuid.uuid4().hex}"


def test_drive_and_control_run_the_scenario_as_the_direct_loop(bus, tmp_path, capsys, config, paper):
    scenario_file = str(SCENARIOS / "paper.toml")
    drive = DriveThread("--bus", bus, "--once", scenario_file)
    try:
        args = parse("control", "--bus", bus, "--duration", "0.3", "--out", str(tmp_path / "run"),
                     "--can-log", str(tmp_path / "can.log"), scenario_file)
        code = dispatch(args)
    finally:
        drive.thread.join(10.0)  # --once: the drive command ends with the master's session
    out = capsys.readouterr().out
    assert code == EXIT_OK and drive.code == EXIT_OK and not drive.thread.is_alive()
    header, rows = read_csv(tmp_path / "run" / "trace.csv")
    expected = run_direct(paper.with_duration(0.3), config)
    for name in ("q1", "q2", "qdot1", "qdot2", "tau1", "tau2"):
        column = header.index(name)
        signal, joint = name[:-1], int(name[-1]) - 1
        assert np.array_equal(rows[:, column], expected.trace[signal][:, joint]), name
    bus_report = json.loads((tmp_path / "run" / "bus.json").read_text())
    assert bus_report["periods"] == 300 and bus_report["mode"] == "lockstep"
    assert (tmp_path / "can.log").stat().st_size > 0
    assert (tmp_path / "run" / "trace.rrd").stat().st_size > 10_000  # the Rerun trace, by default
    assert "bus load: configured 7000 frames/s = 71.5 %" in out
    drive_summary = json.loads(next(line for line in out.splitlines() if line.startswith('{"syncs"')))
    assert drive_summary["syncs"] == 300 and drive_summary["faults"] == []


def test_drive_gone_mid_run_ends_in_the_safe_stop_with_the_trace_kept(bus, tmp_path, capsys):
    scenario_file = str(SCENARIOS / "paper.toml")
    drive = DriveThread("--bus", bus, scenario_file)
    killer = threading.Timer(0.5, drive.stop)
    killer.start()
    try:
        started = time.monotonic()
        args = parse("control", "--bus", bus, "--out", str(tmp_path / "run"), scenario_file)
        code = dispatch(args)
        elapsed = time.monotonic() - started
    finally:
        killer.cancel()
        drive.stop()
    err = capsys.readouterr().err
    assert code == EXIT_SAFE_STOP
    assert "sofntsm control: safe stop: t = " in err
    assert "heartbeat of joint" in err or "no TxPDO" in err
    header, rows = read_csv(tmp_path / "run" / "trace.csv")
    assert 0 < len(rows) < 5000
    assert elapsed < 0.5 + 1.0 + 2.0  # drive gone, then at most the 1 s TPDO timeout (+ margin)


def test_bad_drive_configuration_exits_2_naming_file_key_problem(bus, tmp_path, capsys):
    bad = tmp_path / "drives.toml"
    from bridge.drive_config import DEFAULT_DRIVE_CONFIG

    bad.write_text(DEFAULT_DRIVE_CONFIG.read_text().replace("direction = -1", "direction = 0").replace(
        'eds = "../', f'eds = "{DEFAULT_DRIVE_CONFIG.parent.parent}/'))
    for command in ("control", "drive"):
        args = parse(command, "--bus", bus, "--drives", str(bad), str(SCENARIOS / "paper.toml"))
        assert dispatch(args) == EXIT_BAD_INPUT
        assert f"sofntsm {command}: {bad}: joints[1].direction: must be 1 or -1, got 0" in capsys.readouterr().err


def test_a_bus_load_the_bitrate_cannot_carry_exits_2(bus, tmp_path, capsys):
    from bridge.drive_config import DEFAULT_DRIVE_CONFIG

    slow = tmp_path / "drives.toml"
    slow.write_text(DEFAULT_DRIVE_CONFIG.read_text().replace("bitrate = 1_000_000", "bitrate = 250_000").replace(
        'eds = "../', f'eds = "{DEFAULT_DRIVE_CONFIG.parent.parent}/'))
    args = parse("control", "--bus", bus, "--drives", str(slow), str(SCENARIOS / "paper.toml"))
    assert dispatch(args) == EXIT_BAD_INPUT
    assert "286 % of 250 kbit/s, over the 100 % allowed" in capsys.readouterr().err


def test_no_drives_exits_1(bus, capsys):
    args = parse("control", "--bus", bus, "--startup-timeout", "0.3", str(SCENARIOS / "paper.toml"))
    assert dispatch(args) == 1
    assert "does not answer SDO" in capsys.readouterr().err


def test_safe_stop_before_the_first_period_exits_3_in_the_safe_state(bus, tmp_path, capsys, paper, config):
    """Node 2's TPDO2 never comes: the very first read() stops the run (before run_loop's own
    handling starts); the drives still end disabled."""
    from bridge.bus import BusSpec, open_bus
    from bridge.cia402.profile import State
    from bridge.cia402.drive import VirtualDrives
    from bridge.inprocess import DriveThread
    from bridge.drive_config import DEFAULT_DRIVE_CONFIG
    from plant_fmu.plant import PlantFmu
    from tests.bridge.conftest import LossyBus

    fast = tmp_path / "drives.toml"
    fast.write_text(DEFAULT_DRIVE_CONFIG.read_text().replace("tpdo_timeout_ms = 1000", "tpdo_timeout_ms = 100").replace(
        'eds = "../', f'eds = "{DEFAULT_DRIVE_CONFIG.parent.parent}/'))
    drive_bus = open_bus(BusSpec.parse(bus))
    with PlantFmu() as plant:
        plant.set_parameters(paper.plant_parameters)
        drives = VirtualDrives(LossyBus(drive_bus, lambda msg, n: msg.arbitration_id == 0x282), plant, config,
                               paper.measurement())
        thread = DriveThread(drives, drive_bus)
        thread.start()
        try:
            args = parse("control", "--bus", bus, "--drives", str(fast), "--out", str(tmp_path / "run"),
                         str(SCENARIOS / "paper.toml"))
            code = dispatch(args)
            time.sleep(0.1)  # the drives' thread takes the safe-stop RPDOs
            states = drives.states()
        finally:
            thread.stop()
            drives.close()
            drive_bus.shutdown()
    assert code == EXIT_SAFE_STOP
    assert "safe stop: t = 0.000000 s: no TxPDO2_node2 (0x282)" in capsys.readouterr().err
    assert states == [State.SWITCH_ON_DISABLED, State.SWITCH_ON_DISABLED]  # disabled, then NMT stopped


def test_control_in_real_time_records_its_deadline_misses_as_events(bus, tmp_path, capsys, monkeypatch):
    """As `sofntsm run --mode realtime` does: one warning event per period whose torque went out after
    the next SYNC was due. Every 50th controller step takes 2.5 ms, so there are misses (watchdogs
    tolerant: a loaded machine stalls a process now and then)."""
    import sofntsm.run
    from tests.drive_files import drive_config

    make_controller = sofntsm.run.make_controller

    def slow_controller(*args, **kwargs):
        controller, steps = make_controller(*args, **kwargs), [0]
        fast_step = controller.step

        def step(*step_args):
            steps[0] += 1
            if steps[0] % 50 == 0:
                time.sleep(2.5e-3)
            return fast_step(*step_args)

        controller.step = step
        return controller

    monkeypatch.setattr(sofntsm.run, "make_controller", slow_controller)
    tolerant = str(drive_config(tmp_path, tpdo_missing_periods=500, sync_missing_periods=500,
                                rpdo_missing_periods=500))
    scenario_file = str(SCENARIOS / "paper.toml")
    drive = DriveThread("--bus", bus, "--mode", "realtime", "--drives", tolerant, "--once", scenario_file)
    try:
        args = parse("control", "--bus", bus, "--mode", "realtime", "--drives", tolerant, "--duration", "0.5",
                     "--out", str(tmp_path / "run"), "--rerun", "none", scenario_file)
        code = dispatch(args)
    finally:
        drive.stop()
    assert code == EXIT_OK, capsys.readouterr().err
    timing = json.loads((tmp_path / "run" / "bus.json").read_text())["timing"]
    events = json.loads((tmp_path / "run" / "metrics.json").read_text())["events"]
    misses = [event for event in events if event["text"].startswith("deadline miss")]
    assert len(misses) >= 5 and {event["severity"] for event in misses} == {"warning"}
    assert len(misses) == timing["deadline_misses"] - timing["skipped_periods"]
