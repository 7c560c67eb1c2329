"""`sofntsm run` over the in-process virtual CAN bus (the default transport), as a user runs it."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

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
