"""The commands with an MIT-mode drive file: `sofntsm run` (lockstep and real time) and `sofntsm
drive` + `sofntsm control`, as for CiA 402 (the drive file alone says which protocol)."""

from __future__ import annotations

import json
import subprocess
import sys
import uuid

import numpy as np

from sofntsm.cli import EXIT_OK, dispatch
from tests.bridge.conftest import SCENARIOS, run_direct
from tests.bridge.mit.conftest import MIT_FILE, ROOT
from tests.bridge.test_commands import DriveThread, parse, read_csv

PAPER = SCENARIOS / "paper.toml"


def sofntsm(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sofntsm.cli", *args], capture_output=True, text=True, timeout=300,
                          cwd=ROOT)


def test_the_paper_run_over_mit_drives_tracks_as_over_cia402(tmp_path):
    iae = {}
    for name, drives in (("mit", str(MIT_FILE)), ("cia402", None)):
        out = tmp_path / name
        result = sofntsm("run", str(PAPER), "--out", str(out), "--rerun", "none",
                         *(("--drives", drives) if drives else ()))
        assert result.returncode == 0, result.stderr
        metrics = json.loads((out / "metrics.json").read_text())
        iae[name] = np.array(list(metrics["metrics"]["iae"].values()))
        assert metrics["safe_stop"] is None and metrics["clamped_commands"] == 0
    bus = json.loads((tmp_path / "mit" / "bus.json").read_text())
    assert bus["configured_load"]["frames_per_s"] == 4000 and bus["configured_load"]["percent_worst_case"] == 50.0
    assert np.all(np.abs(iae["mit"] / iae["cia402"] - 1) < 0.01), iae


def test_a_real_time_run_over_mit_drives(tmp_path):
    out = tmp_path / "rt"
    result = sofntsm("run", str(PAPER), "--mode", "realtime", "--duration", "0.3", "--out", str(out),
                     "--rerun", "none", "--drives", str(MIT_FILE))
    assert result.returncode == 0, result.stderr
    bus = json.loads((out / "bus.json").read_text())
    assert bus["mode"] == "realtime" and bus["periods"] == 300
    assert 900 <= bus["timing"]["sync_period"]["p50_us"] <= 1100


def test_drive_and_control_with_an_mit_drive_file(tmp_path, capsys, paper, mit):
    bus = f"virtual:mit-{uuid.uuid4().hex}"
    drive = DriveThread("--bus", bus, "--once", "--drives", str(MIT_FILE), str(PAPER))
    try:
        code = dispatch(parse("control", "--bus", bus, "--duration", "0.3", "--out", str(tmp_path / "run"),
                              "--rerun", "none", "--drives", str(MIT_FILE), str(PAPER)))
    finally:
        drive.thread.join(10.0)  # --once: the drive command ends with the master's session
    out = capsys.readouterr().out
    assert code == EXIT_OK and drive.code == EXIT_OK and not drive.thread.is_alive()
    assert "READY drives 1, 2 on virtual:mit-" in out
    header, rows = read_csv(tmp_path / "run" / "trace.csv")
    expected = run_direct(paper.with_duration(0.3), mit)
    for name in ("q1", "q2", "qdot1", "qdot2", "tau1", "tau2"):
        signal, joint = name[:-1], int(name[-1]) - 1
        assert np.array_equal(rows[:, header.index(name)], expected.trace[signal][:, joint]), name
    summary = json.loads(next(line for line in out.splitlines() if line.startswith('{"periods"')))
    assert summary["periods"] == 300 and summary["commands_taken"] == 600 and summary["faults"] == []
    assert summary["replies_sent"] == 2 + 600 + 2  # enter, the commands, exit
