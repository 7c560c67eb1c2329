"""`sofntsm run` over the in-process virtual CAN bus (the default transport), as a user runs it."""

import json
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.drive_files import drive_config

ROOT = Path(__file__).parents[2]
PAPER = ROOT / "scenarios" / "paper.toml"
DRIVES = ROOT / "bridge" / "drives" / "virtual_two_link.toml"


def sofntsm(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sofntsm.cli", *args], capture_output=True, text=True, timeout=300)


def test_lockstep_run_over_the_virtual_bus_reports_its_bus(tmp_path):
    out = tmp_path / "bus"
    result = sofntsm("run", str(PAPER), "--duration", "0.5", "--out", str(out), "--rerun", "none",
                     "--can-log", str(tmp_path / "can.log"))
    assert result.returncode == 0, result.stderr
    assert "over virtual" in result.stdout and "bus load" in result.stdout
    bus = json.loads((out / "bus.json").read_text())
    assert bus["mode"] == "lockstep" and bus["periods"] == 500
    # SYNC + 2 TPDOs + 1 RPDO per joint and period: 7 frames per ms
    assert abs(bus["measured_load"]["frames_per_s"] - 7000) < 50
    assert json.loads((out / "metrics.json").read_text())["bus"] == bus
    log_lines = (tmp_path / "can.log").read_text().splitlines()
    assert len(log_lines) > 7 * 500  # every cyclic frame, plus start-up


def test_bus_run_tracks_like_the_direct_one_within_the_codec_resolution(tmp_path):
    traces = {}
    for bus in ("virtual", "direct"):
        out = tmp_path / bus
        assert sofntsm("run", str(PAPER), "--duration", "1.0", "--bus", bus, "--out", str(out),
                       "--rerun", "none").returncode == 0
        traces[bus] = np.genfromtxt(out / "trace.csv", delimiter=",", names=True)
    # quantization of 10 urad (position) and 1 per mille of rated torque: close, not identical
    for column in ("q_true1", "q_true2"):
        difference = np.abs(traces["virtual"][column] - traces["direct"][column]).max()
        assert 0 < difference < 1e-3


def test_real_time_run_records_its_timing_on_the_wall_clock(tmp_path):
    from tests.rerun.rrd import entity_paths

    out = tmp_path / "rt"
    # what is shown is the timing recorded; a shared CI machine stalls a process for tens of ms now
    # and then, which the shipped watchdogs rightly take for a lost master (tests/bridge/test_faults.py)
    tolerant = drive_config(tmp_path, tpdo_missing_periods=500, sync_missing_periods=500, rpdo_missing_periods=500)
    result = sofntsm("run", str(PAPER), "--mode", "realtime", "--duration", "0.5", "--out", str(out),
                     "--drives", str(tolerant))
    assert result.returncode == 0, result.stderr
    timing = json.loads((out / "bus.json").read_text())["timing"]
    assert {"sync_period", "sync_jitter", "sync_to_tpdos", "deadline_misses"} <= set(timing)
    assert 800 < timing["sync_period"]["p50_us"] < 1200
    assert {"/realtime/sync_period_us", "/realtime/sync_to_tpdos_us"} <= entity_paths(out / "trace.rrd")
    # every period whose torque went out after the next SYNC was due is an event of the run
    events = json.loads((out / "metrics.json").read_text())["events"]
    misses = [event for event in events if event["text"].startswith("deadline miss")]
    assert {event["severity"] for event in misses} <= {"warning"}
    late = timing["deadline_misses"] - timing["skipped_periods"]
    assert len(misses) == late


def test_a_bad_drive_configuration_is_one_line_and_exit_2(tmp_path):
    drives = tmp_path / "drives.toml"
    drives.write_text(DRIVES.read_text().replace("node_id = 1\n", "node_id = 200\n")
                      .replace('eds = "../', f'eds = "{ROOT}/bridge/'))
    result = sofntsm("run", str(PAPER), "--duration", "0.1", "--drives", str(drives), "--out", str(tmp_path / "x"))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and str(drives) in lines[0] and "node_id" in lines[0], lines
    assert not (tmp_path / "x").exists()


def test_run_over_a_named_bus_runs_master_and_drives_there(tmp_path):
    out = tmp_path / "named"
    result = sofntsm("run", str(PAPER), "--duration", "0.2", "--bus", "virtual:my-bench", "--out", str(out),
                     "--rerun", "none")
    assert result.returncode == 0, result.stderr
    assert "over virtual:my-bench" in result.stdout
    assert json.loads((out / "bus.json").read_text())["periods"] == 200


def test_an_unknown_bus_interface_is_refused_by_the_parser(tmp_path):
    result = sofntsm("run", str(PAPER), "--bus", "carrier-pigeon:1", "--out", str(tmp_path / "x"))
    assert result.returncode == 2 and "unknown python-can interface 'carrier-pigeon'" in result.stderr
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("command", ["drive", "control"])
def test_the_two_sides_of_a_bus_refuse_direct_in_one_line(tmp_path, command):
    result = sofntsm(command, "--bus", "direct", str(PAPER))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"sofntsm {command}: --bus direct: "), lines


def test_drive_ended_by_sigterm_exits_130():
    proc = subprocess.Popen([sys.executable, "-m", "sofntsm.cli", "drive", "--bus", "virtual:alone", str(PAPER)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        ready = proc.stdout.readline()  # blocks until the drives are up (or the process ends)
        assert ready.startswith("READY drives 1, 2 on virtual:alone"), proc.stderr.read()
        proc.send_signal(signal.SIGTERM)  # our own child, by PID
        out, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == 130, err
    assert err.strip().splitlines() == ["sofntsm drive: interrupted"]
    assert json.loads(out.strip().splitlines()[-1])["faults"] == []  # the drives closed and reported


def test_compare_over_the_bus_writes_a_can_log_per_controller(tmp_path):
    result = sofntsm("compare", str(PAPER), "--duration", "0.1", "--controllers", "sofntsm", "mobayen",
                     "--out", str(tmp_path / "cmp"), "--rerun", "none", "--can-log", str(tmp_path / "can.log"))
    assert result.returncode == 0, result.stderr
    assert sorted(p.name for p in tmp_path.glob("*.log")) == ["can-mobayen.log", "can-sofntsm.log"]
    for name in ("sofntsm", "mobayen"):
        assert len((tmp_path / f"can-{name}.log").read_text().splitlines()) > 7 * 100
