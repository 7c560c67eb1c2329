"""A study killed mid-way (SIGKILL, nothing cleaned up) resumes with --resume: the runs it finished
are kept as they are, only the others run, and the table is whole."""

import os
import signal
import subprocess
import sys
import time

from tests.study.studies import sofntsm, table_without_wall_time, write_study

GRID = """
[[axes]]
key = "plant.load_change.m2"
linspace = { start = 1.5, stop = 3.0, num = 12 }
"""  # 12 points, 24 runs of 0.3 s


def test_a_killed_study_resumes_without_redoing_finished_runs(tmp_path):
    study = write_study(tmp_path, GRID, scenario="paper.toml", duration_s=0.3)
    out = tmp_path / "out"
    results = out / "results"
    # its own session: the kill reaches the study process and its pool workers, nothing else
    process = subprocess.Popen([sys.executable, "-m", "sofntsm.cli", "sweep", str(study), "--out", str(out),
                                "--workers", "1"], start_new_session=True, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 300
        while not (results.is_dir() and len(list(results.glob("*.json"))) >= 3):
            assert process.poll() is None, "the study ended before it could be killed"
            assert time.monotonic() < deadline
            time.sleep(0.05)
    finally:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()
    finished = {file.name: file.stat().st_mtime_ns for file in results.glob("*.json")}
    assert 3 <= len(finished) < 24
    assert not (out / "results.parquet").exists()

    again = sofntsm("sweep", str(study), "--out", str(out), "--workers", "2")
    assert again.returncode == 2 and "--resume" in again.stderr  # never silently over an earlier study

    resumed = sofntsm("sweep", str(study), "--out", str(out), "--workers", "2", "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert f"({24 - len(finished)} on local, {len(finished)} kept from before)" in resumed.stdout
    for name, mtime_ns in finished.items():
        assert (results / name).stat().st_mtime_ns == mtime_ns  # not run again
    table = table_without_wall_time(out)
    assert table.num_rows == 24 and table.column("point").to_pylist() == [p for p in range(12) for _ in range(2)]
    assert table.column("error").null_count == 24

    # the same table as the study run whole, in one go
    whole = sofntsm("sweep", str(study), "--out", str(tmp_path / "whole"), "--workers", "2")
    assert whole.returncode == 0, whole.stderr
    assert table_without_wall_time(tmp_path / "whole").equals(table)
