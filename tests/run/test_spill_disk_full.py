"""`sofntsm run` whose spilled trace meets a full disk (injected: the spill file's writes fail with ENOSPC
past a few blocks) ends as a safe stop: exit 3, one line naming TMPDIR and the problem, and the run
folder written with the trace up to the last period complete on disk."""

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
BLOCK = 333

RUN = """
import errno, sys
import core.trace
class FullDisk(core.trace.SpillFile):
    written = 0
    def _write_at(self, values, offset):  # room for `room_blocks` blocks of this file's width
        if FullDisk.written + values.nbytes > float(sys.argv[1]) * {block} * self.width * 8:
            raise OSError(errno.ENOSPC, "No space left on device")
        FullDisk.written += values.nbytes
        super()._write_at(values, offset)
core.trace.SpillFile = FullDisk
core.trace.TRACE_MEMORY_BUDGET_BYTES, core.trace.SPILL_BLOCK_ROWS = 0, {block}
from sofntsm.cli import main
sys.exit(main(sys.argv[2:]))
""".format(block=BLOCK)


@pytest.mark.parametrize("bus", ["direct", "virtual"])
def test_a_full_disk_under_a_spilled_trace_ends_the_run_as_a_safe_stop_with_its_outputs(tmp_path, bus):
    spill, out = tmp_path / "spill", tmp_path / "out"
    spill.mkdir()
    done = subprocess.run([sys.executable, "-c", RUN, "2.5", "run", str(PAPER), "--duration", "1.5", "--bus", bus,
                           "--rerun", "none", "--out", str(out)], capture_output=True, text=True, timeout=300,
                          env={**os.environ, "TMPDIR": str(spill), "PYTHONPATH": str(ROOT)}, cwd=ROOT)
    assert done.returncode == 3, done.stderr
    assert "Traceback" not in done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("sofntsm run: safe stop: writing the trace's spill file in ")
    assert f"{spill.resolve()} (TMPDIR)" in last and "No space left on device (ENOSPC)" in last
    kept = 2 * BLOCK  # the third block's write fails: periods 0 .. 665 are complete on disk
    assert f"of 999 periods recorded the trace keeps the {kept} complete on disk (up to period {kept - 1})" in last
    trace = np.genfromtxt(out / "trace.csv", delimiter=",", names=True)
    assert len(trace) == kept
    np.testing.assert_allclose(trace["t"], np.arange(kept) * 1e-3, rtol=0, atol=1e-12)
    assert np.isfinite(trace["tau1"]).all()
    summary = json.loads((out / "metrics.json").read_text())
    assert "ENOSPC" in summary["safe_stop"] and summary["metrics"]
    assert os.listdir(spill) == []  # nothing left behind
