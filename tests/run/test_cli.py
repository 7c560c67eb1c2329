"""`sofntsm run` and `sofntsm compare` on the paper scenario, as a user runs them."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

PAPER = Path(__file__).parents[2] / "scenarios" / "paper.toml"


def sofntsm(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sofntsm.cli", *args], capture_output=True, text=True, timeout=300)


def test_run_prints_metrics_and_writes_metrics_and_trace(tmp_path):
    out = tmp_path / "paper"
    result = sofntsm("run", str(PAPER), "--duration", "1.0", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert "IAE" in result.stdout and f"written: {out}" in result.stdout
    assert (out / "trace.rrd").stat().st_size > 100_000  # the Rerun trace, by default
    summary = json.loads((out / "metrics.json").read_text())
    assert summary["controller"] == "sofntsm" and summary["duration_s"] == 1.0
    trace = np.genfromtxt(out / "trace.csv", delimiter=",", names=True)
    assert len(trace) == 1000
    # the metrics file agrees with the trace it was written with
    iae = np.trapezoid(np.abs(trace["q_true1"] - trace["q_desired1"]), trace["t"])
    assert summary["metrics"]["iae"]["joint1"] == pytest.approx(iae, rel=1e-12)


def test_run_with_another_controller(tmp_path):
    result = sofntsm("run", str(PAPER), "--controller", "mobayen", "--duration", "0.2", "--out", str(tmp_path / "m"))
    assert result.returncode == 0, result.stderr
    assert json.loads((tmp_path / "m" / "metrics.json").read_text())["controller"] == "mobayen"


def test_compare_prints_a_table_4_layout_for_the_three_controllers(tmp_path):
    result = sofntsm("compare", str(PAPER), "--duration", "0.5", "--out", str(tmp_path / "cmp"))
    assert result.returncode == 0, result.stderr
    for name in ("sofntsm", "boukattaya", "mobayen"):
        row = next(line for line in result.stdout.splitlines() if line.startswith(name))
        iae = json.loads((tmp_path / "cmp" / name / "metrics.json").read_text())["metrics"]["iae"]
        assert f"{iae['joint1']:.5g}" in row
    assert "IAE" in result.stdout and "ITAE" in result.stdout and "ISV" in result.stdout


def test_compare_records_every_controller_in_one_rrd(tmp_path):
    from tests.rerun.rrd import blueprint_views, scalar_series

    out = tmp_path / "cmp"
    result = sofntsm("compare", str(PAPER), "--duration", "0.3", "--bus", "direct", "--out", str(out))
    assert result.returncode == 0, result.stderr
    for name in ("sofntsm", "boukattaya", "mobayen"):
        trace = np.genfromtxt(out / name / "trace.csv", delimiter=",", names=True)
        np.testing.assert_array_equal(scalar_series(out / "compare.rrd", f"/{name}/tau/1")[1], trace["tau1"])
    assert blueprint_views(out / "compare.rrd")


def test_unknown_controller_is_refused_by_the_parser(tmp_path):
    result = sofntsm("run", str(PAPER), "--controller", "lqr")
    assert result.returncode == 2 and "invalid choice: 'lqr'" in result.stderr


def test_report_of_a_compare_folder(tmp_path):
    out = tmp_path / "cmp"
    assert sofntsm("compare", str(PAPER), "--duration", "0.3", "--out", str(out), "--rerun", "none").returncode == 0
    assert not (out / "compare.rrd").exists()
    result = sofntsm("report", str(out))
    assert result.returncode == 0, result.stderr
    report = (out / "report" / "report.md").read_text()
    for name in ("sofntsm", "boukattaya", "mobayen"):
        assert f"| {name} |" in report or f"| {name} [" in report  # a clamped run is marked "name [k]"
    assert (out / "report" / "fig12_positions.png").stat().st_size > 10_000


def test_report_of_something_else_is_refused(tmp_path):
    result = sofntsm("report", str(tmp_path))
    assert result.returncode == 2 and "not a run folder" in result.stderr


def test_the_rrd_written_in_the_background_is_the_runs_trace(tmp_path):
    from tests.rerun.rrd import blueprint_views, scalar_series

    out = tmp_path / "paper"
    assert sofntsm("run", str(PAPER), "--duration", "0.5", "--out", str(out)).returncode == 0
    trace = np.genfromtxt(out / "trace.csv", delimiter=",", names=True)
    for entity, column in (("/q/1", "q1"), ("/tau/2", "tau2"), ("/v_hat/0", "v_hat1")):
        t_s, values = scalar_series(out / "trace.rrd", entity)
        np.testing.assert_array_equal(values, trace[column])
        np.testing.assert_array_equal(t_s, np.rint(trace["t"] * 1e9).astype(np.int64))  # ns
    assert blueprint_views(out / "trace.rrd")


def test_rerun_file_puts_the_trace_there_and_none_in_the_run_folder(tmp_path):
    from tests.rerun.rrd import scalar_series

    out, rrd = tmp_path / "paper", tmp_path / "elsewhere" / "mine.rrd"
    result = sofntsm("run", str(PAPER), "--duration", "0.2", "--bus", "direct", "--out", str(out), "--rerun", str(rrd))
    assert result.returncode == 0, result.stderr
    assert not (out / "trace.rrd").exists() and sorted(p.name for p in rrd.parent.iterdir()) == ["mine.rrd"]
    trace = np.genfromtxt(out / "trace.csv", delimiter=",", names=True)
    np.testing.assert_array_equal(scalar_series(rrd, "/e/1")[1], trace["e1"])


def test_a_direct_run_loads_neither_scipy_nor_the_can_stack(tmp_path):
    """Each costs a CLI start 0.07-0.4 s of imports; a direct run of the paper scenario needs neither
    (scipy only for CSV references, python-can and canopen only on a bus)."""
    probe = ("import sys; from sofntsm.cli import main; "
             f"code = main(['run', {str(PAPER)!r}, '--bus', 'direct', '--duration', '0.05', '--rerun', 'none', "
             f"'--out', {str(tmp_path / 'run')!r}]); "
             "print(sorted(m for m in ('scipy', 'can', 'canopen', 'rerun') if m in sys.modules)); sys.exit(code)")
    result = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines()[-1] == "[]"


def children_of(pid: int) -> list[int]:
    """Processes whose parent is pid, from /proc (field 4 of /proc/PID/stat, after the command name)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:  # ended meanwhile
            continue
        if int(fields[1]) == pid:
            found.append(int(stat.parent.name))
    return found


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_run_leaves_nothing_behind(tmp_path, sig):
    """Mid-run: one line, exit 130, no run folder, no staging folder, no trace-writer child."""
    out = tmp_path / "long"
    proc = subprocess.Popen([sys.executable, "-m", "sofntsm.cli", "run", str(PAPER), "--bus", "direct",
                             "--duration", "300", "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        deadline = time.monotonic() + 60
        children = []
        while not children and time.monotonic() < deadline:  # the trace writer is forked before the run
            children = children_of(proc.pid)
            time.sleep(0.05)
        time.sleep(0.5)  # into the run
        proc.send_signal(sig)  # our own child, by PID
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == 130, err
    assert err.strip().splitlines() == ["sofntsm run: interrupted"]
    assert list(tmp_path.iterdir()) == []
    assert children
    for pid in children:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
