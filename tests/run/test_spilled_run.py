"""`sofntsm run` with its trace spilled to disk (a memory budget forced to nothing, blocks and chunks
of a few hundred periods) writes the run folder of the trace held in memory: trace.csv and
metrics.json byte for byte, trace.npz's arrays, the .rrd's series; and leaves no spill file."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

PAPER = Path(__file__).parents[2] / "scenarios" / "paper.toml"
ROOT = Path(__file__).parents[2]

# the same chunks either way (the metrics' sums over chunks are the chunks' sums), only the budget differs
RUN = """
import atexit, sys
import core.metrics, core.trace, sofntsm.rerun_log
made = []
class Counted(core.trace.SpillFile):
    def __init__(self, *args, **kwargs):
        made.append(args)
        super().__init__(*args, **kwargs)
core.trace.SpillFile = Counted
atexit.register(lambda: print(f"spill files made: {len(made)}", file=sys.stderr))
core.trace.TRACE_MEMORY_BUDGET_BYTES = int(sys.argv[1])
core.trace.SPILL_BLOCK_ROWS, core.metrics._ROWS_PER_CHUNK, sofntsm.rerun_log._ROWS_PER_CHUNK = 333, 777, 500
from sofntsm.cli import main
sys.exit(main(sys.argv[2:]))
"""


def run(budget: int, out: Path, spill: Path, *args: str) -> str:
    spill.mkdir(exist_ok=True)
    done = subprocess.run([sys.executable, "-c", RUN, str(budget), "run", str(PAPER), "--duration", "1.5",
                           "--out", str(out), *args], capture_output=True, text=True, timeout=300,
                          env={**os.environ, "TMPDIR": str(spill), "PYTHONPATH": str(ROOT)}, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert os.listdir(spill) == []  # nothing left behind, nothing ever named
    return done.stderr.splitlines()[-1]


@pytest.mark.parametrize("bus", [["--bus", "direct"], ["--bus", "virtual"]])
def test_a_spilled_run_writes_the_folder_of_one_in_memory(tmp_path, bus):
    assert run(10**10, tmp_path / "memory", tmp_path / "spill", *bus) == "spill files made: 0"
    assert run(0, tmp_path / "spilled", tmp_path / "spill", *bus) == "spill files made: 1"
    memory, spilled = tmp_path / "memory", tmp_path / "spilled"
    assert sorted(os.listdir(memory)) == sorted(os.listdir(spilled))
    assert (memory / "trace.csv").read_bytes() == (spilled / "trace.csv").read_bytes()
    summaries = [json.loads((folder / "metrics.json").read_text()) for folder in (memory, spilled)]
    for summary in summaries:
        summary.pop("wall_time_s")
        summary.pop("bus", None)  # a bus run's timing
    assert summaries[0] == summaries[1] and summaries[0]["metrics"]
    with np.load(memory / "trace.npz") as a, np.load(spilled / "trace.npz") as b:
        assert a.files == b.files and all(np.array_equal(a[name], b[name]) for name in a.files)

    from tests.rerun.rrd import entity_rows, scalar_series

    trace = np.genfromtxt(spilled / "trace.csv", delimiter=",", names=True)
    for entity, column in (("/q/1", "q1"), ("/tau/2", "tau2")):
        t_ns, values = scalar_series(spilled / "trace.rrd", entity)
        np.testing.assert_array_equal(values, trace[column])
        np.testing.assert_array_equal(t_ns, np.rint(trace["t"] * 1e9).astype(np.int64))
    assert len(entity_rows(spilled / "trace.rrd", "/arm/actual")["sim_time"]) == len(trace)


def test_a_spilled_run_records_its_rows_flat_as_one_in_memory(monkeypatch):
    """The run loop takes the trace's record_row as declared: spilled, the spilling one, so every
    period goes as a flat row and none by name (Trace.record, the slow path for signals that change)."""
    import core.trace
    from core.scenario import load_scenario
    from sofntsm.run import run_direct

    monkeypatch.setattr(core.trace, "TRACE_MEMORY_BUDGET_BYTES", 0)
    monkeypatch.setattr(core.trace, "SPILL_BLOCK_ROWS", 64)
    by_name = []
    record = core.trace.Trace.record
    monkeypatch.setattr(core.trace.Trace, "record", lambda self, k, values: (by_name.append(k), record(self, k, values)))
    run = run_direct(load_scenario(PAPER).with_duration(0.3), "sofntsm")
    assert run.result.trace.spilled and run.result.trace.length == 300
    assert by_name == []
