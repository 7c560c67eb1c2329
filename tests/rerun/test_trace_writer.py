"""The child process that writes `sofntsm run`'s trace.rrd: what it writes is the run's trace, a
failure in it reaches the parent with the child's own message, and a run that never sends is ended."""

from __future__ import annotations

import os
from types import SimpleNamespace

import numpy as np
import pytest

from core.events import Event
from sofntsm.trace_writer import FORK_AVAILABLE, ForkedTraceWriter, TraceWriterError
from tests.rerun.rrd import scalar_series
from tests.rerun.test_rerun_log import expected_ns, synthetic_trace

pytestmark = pytest.mark.skipif(not FORK_AVAILABLE, reason="no os.fork on this platform (the CLI writes the trace in-process there)")


def finished_run(trace) -> SimpleNamespace:
    """What ForkedTraceWriter.send reads of a CompletedRun."""
    return SimpleNamespace(result=SimpleNamespace(trace=trace, events=[Event(0.1, "load change: m2 1.5 kg -> 2 kg")]),
                           scenario=SimpleNamespace(name="synthetic", plant_parameters={"l1": 1.0, "l2": 0.8}),
                           controller="sofntsm", wall_series=None)


class Unequal:
    """A trace whose signals disagree on their length: log_run refuses it."""

    length = 3
    signals = {"t": np.arange(3) * 1e-3, "q": np.zeros((2, 2))}


def test_the_child_writes_the_runs_trace(tmp_path):
    trace = synthetic_trace(seed=11, n=200)
    with ForkedTraceWriter() as writer:
        writer.send(finished_run(trace), tmp_path / "trace.rrd")()
    t_ns, values = scalar_series(tmp_path / "trace.rrd", "/tau/2")
    np.testing.assert_array_equal(values, trace["tau"][:, 1])
    np.testing.assert_array_equal(t_ns, expected_ns(trace["t"]))


def test_a_failure_in_the_child_reaches_the_parent_with_its_message(tmp_path):
    with ForkedTraceWriter() as writer:
        wait = writer.send(finished_run(Unequal()), tmp_path / "trace.rrd")
        with pytest.raises(TraceWriterError, match="signal 'q' has 2 rows, 't' has 3"):
            wait()
    assert not list(tmp_path.iterdir())  # no trace.rrd, not even a partial one


def test_a_writer_never_sent_a_run_is_ended():
    with ForkedTraceWriter() as writer:
        pid = writer._pid
        os.kill(pid, 0)  # it runs
    with pytest.raises(ChildProcessError):  # ended and reaped: no such child any more
        os.waitpid(pid, os.WNOHANG)


@pytest.mark.parametrize("delay_s", [0.0, 0.01, 0.05])
def test_a_child_ended_mid_write_leaves_no_partial_file(tmp_path, delay_s):
    import time

    to = tmp_path / "trace.rrd"
    with ForkedTraceWriter() as writer:
        writer.send(finished_run(synthetic_trace(seed=5, n=2000)), to)
        time.sleep(delay_s)
    assert [p.name for p in tmp_path.iterdir()] in ([], ["trace.rrd"])  # complete or absent, never partial
