"""A spilled trace whose file cannot be written (a full disk, injected) ends cut to the periods complete
on disk, with one line saying where and why; a short write is completed or is ENOSPC; the run loop
ends such a run as a safe stop."""

import errno

import numpy as np
import pytest

import core.trace
import core.trace_spill
from controller.sofntsm import Sofntsm
from controller.two_link import TwoLinkArm
from core.hardware import JointSample
from core.loop import GridReference, run_loop
from core.references import paper_reference
from core.trace import Trace, TraceSpillError

LAYOUT = {"t": (), "q": (2,), "tau": (2,)}
WIDTH = 5
BLOCK = 7


class FullDisk(core.trace_spill.SpillFile):
    """A spill file on a file system with room for `room_bytes` (all such files together): the write
    that would go past it writes nothing and fails with ENOSPC (or EIO: `failure`)."""

    room_bytes = 0
    failure = errno.ENOSPC
    written = 0

    def _write_at(self, values, offset):
        if FullDisk.written + values.nbytes > FullDisk.room_bytes:
            raise OSError(FullDisk.failure, "injected: " + errno.errorcode[FullDisk.failure])
        FullDisk.written += values.nbytes
        super()._write_at(values, offset)


@pytest.fixture
def full_disk(monkeypatch):
    monkeypatch.setattr(core.trace, "SpillFile", FullDisk)
    monkeypatch.setattr(core.trace, "SPILL_BLOCK_ROWS", BLOCK)
    for name, value in (("written", 0), ("room_bytes", 0), ("failure", errno.ENOSPC)):  # each test its own disk
        monkeypatch.setattr(FullDisk, name, value)
    return FullDisk


def rows(n):
    return [[k * 1e-3, k + 0.25, -k, 2.0 * k, 0.5] for k in range(n)]


def test_a_failed_block_write_cuts_the_trace_to_the_blocks_on_disk(full_disk, tmp_path):
    full_disk.room_bytes = int(2.5 * BLOCK * WIDTH * 8)  # two blocks and the first columns of a third
    trace = Trace(100, memory_budget_bytes=0, spill_folder=tmp_path)
    trace.declare(LAYOUT)
    recorded = rows(100)
    with pytest.raises(TraceSpillError) as stopped:
        for k, row in enumerate(recorded):
            trace.record_row(k, row)
    assert k == 3 * BLOCK  # the period whose block change writes the third block
    assert trace.length == 2 * BLOCK  # the third block's columns on disk in part: not kept
    message = str(stopped.value)
    assert "\n" not in message and str(tmp_path) in message and "(ENOSPC)" in message
    assert f"of {3 * BLOCK} periods recorded the trace keeps the {2 * BLOCK} complete on disk" in message
    np.testing.assert_array_equal(trace["t"], np.array(recorded)[:2 * BLOCK, 0])
    np.testing.assert_array_equal(next(trace.chunks(1000))["tau"], np.array(recorded)[:2 * BLOCK, 3:])
    trace.flush()  # nothing more to write: no second failure
    trace.write_csv(tmp_path / "trace.csv")
    assert len((tmp_path / "trace.csv").read_text().splitlines()) == 1 + 2 * BLOCK


def test_the_last_periods_failing_at_flush_cut_the_trace_too(full_disk, tmp_path):
    full_disk.room_bytes, full_disk.failure = BLOCK * WIDTH * 8, errno.EIO
    trace = Trace(100, memory_budget_bytes=0, spill_folder=tmp_path)
    trace.declare(LAYOUT)
    for k, row in enumerate(rows(BLOCK + 3)):  # one block on disk, three periods in memory
        trace.record_row(k, row)
    with pytest.raises(TraceSpillError, match=r"\(EIO\); of 10 periods recorded the trace keeps the 7 complete on disk \(up to period 6\)"):
        trace.flush()
    assert trace.length == BLOCK and len(trace["q"]) == BLOCK


def test_a_spill_file_that_cannot_be_made_leaves_the_trace_as_it_was(monkeypatch, tmp_path):
    trace = Trace(100, memory_budget_bytes=100 * 8, spill_folder=tmp_path / "missing")
    trace.record(0, {"t": 0.0})  # one column fits the budget
    with pytest.raises(TraceSpillError, match="making the trace's spill file in .*missing"):
        trace.record(1, {"t": 1e-3, "q": np.zeros(2)})  # three do not: a spill file in a folder that is not there
    assert not trace.spilled and trace.names() == ["t"] and trace.length == 1
    trace.record(1, {"t": 1e-3})
    assert trace["t"].tolist() == [0.0, 1e-3]


def test_a_short_write_is_completed_and_one_that_writes_nothing_is_enospc(monkeypatch, tmp_path):
    spill = core.trace_spill.SpillFile(4, 3, tmp_path)
    pwrite, calls = core.trace_spill.os.pwrite, []

    def short(fd, data, offset):  # at most 5 bytes per call, as a disk filling up may do
        calls.append(offset)
        return pwrite(fd, memoryview(data).cast("B")[:5], offset)

    monkeypatch.setattr(core.trace_spill.os, "pwrite", short)
    values = np.arange(12.0).reshape(4, 3)
    spill.write_rows(0, values)
    assert len(calls) > 3
    monkeypatch.setattr(core.trace_spill.os, "pwrite", pwrite)
    np.testing.assert_array_equal(spill.read(range(3), 0, 4), values)

    monkeypatch.setattr(core.trace_spill.os, "pwrite", lambda fd, data, offset: 0 if offset else pwrite(fd, data, offset))
    with pytest.raises(OSError) as failed:
        spill.write_rows(0, values)
    assert failed.value.errno == errno.ENOSPC
    spill.close()


class StillArm:
    """Hardware holding two joints still whatever the torque; whether it went to its safe state."""

    n_joints = 2

    def __init__(self):
        self.k, self.stopped = 0, False

    def start(self, t0):
        self.k = 0

    def read(self):
        return JointSample(self.k * 1e-3, np.array([0.2, 2.1]), np.zeros(2))

    def write(self, tau):
        self.k += 1

    def applied(self):
        return None

    def diagnostics(self):
        return {}

    def events(self):
        return []

    def stop(self):
        self.stopped = True


@pytest.mark.parametrize("room_blocks", [2.5, 0.0, 14.1])  # a block change fails, the first, the last periods
def test_the_run_loop_ends_a_run_whose_trace_cannot_be_written_as_a_safe_stop(full_disk, monkeypatch, room_blocks):
    reference = GridReference(paper_reference(), 0.0, 1e-3, 100)

    def run():
        hardware = StillArm()
        return run_loop(Sofntsm(TwoLinkArm.paper_nominal(), reference), hardware, reference, 1e-3, 100), hardware

    width = run()[0].trace.width  # in memory: the run's floats per period
    monkeypatch.setattr(core.trace, "TRACE_MEMORY_BUDGET_BYTES", 0)
    full_disk.room_bytes = int(room_blocks * BLOCK * width * 8)
    result, hardware = run()
    assert result.trace.spilled and hardware.stopped  # the safe state
    assert result.safe_stop and "(ENOSPC)" in result.safe_stop and "(TMPDIR)" in result.safe_stop
    assert result.trace.length == int(room_blocks) * BLOCK  # 100 periods: 14 blocks and 2 periods
    assert result.events[-1].severity == "error" and result.events[-1].text == f"safe stop: {result.safe_stop}"
    if result.trace.length:
        assert result.events[-1].t_s == result.trace["t"][-1] == pytest.approx((result.trace.length - 1) * 1e-3)
