"""The child process that writes `sofntsm run`'s trace.rrd: what it writes is the run's trace, a
failure in it reaches the parent with the child's own message, and a run that never sends is ended."""

from __future__ import annotations

import os
import threading
from types import SimpleNamespace

import numpy as np
import pytest

from controller.two_link import TwoLinkArm
from core.events import Event
from sofntsm.trace_writer import FORK_AVAILABLE, ForkedTraceWriter, TraceWriterError
from tests.rerun.rrd import entity_rows, scalar_series
from tests.rerun.test_rerun_log import expected_ns, synthetic_trace

pytestmark = pytest.mark.skipif(not FORK_AVAILABLE, reason="no os.fork on this platform (the CLI writes the trace in-process there)")


def finished_run(trace, model=TwoLinkArm.paper_nominal()) -> SimpleNamespace:
    """What ForkedTraceWriter.send reads of a CompletedRun."""
    return SimpleNamespace(result=SimpleNamespace(trace=trace, events=[Event(0.1, "load change: m2 1.5 kg -> 2 kg")]),
                           scenario=SimpleNamespace(name="synthetic", model=model),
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


class Unpicklable:
    """A nominal model that cannot be sent to the child (it holds a lock)."""

    def __init__(self, arm):
        self.arm, self.lock = arm, threading.Lock()

    def joint_positions(self, q):
        return self.arm.joint_positions(q)


def test_a_model_that_does_not_pickle_has_its_arm_drawn_from_points_computed_here(tmp_path):
    arm = TwoLinkArm.paper_nominal()
    trace = synthetic_trace(seed=12, n=50)
    with ForkedTraceWriter() as writer:
        writer.send(finished_run(trace, Unpicklable(arm)), tmp_path / "trace.rrd")()
    strips = entity_rows(tmp_path / "trace.rrd", "/arm/actual")["LineStrips2D:strips"]
    tips = arm.joint_positions(trace["q_true"])[:, 2, :2] * [1.0, -1.0]  # the 2-D view's y points down
    np.testing.assert_allclose([strip[0][2] for strip in strips], tips, atol=1e-6)


def test_a_failure_in_the_child_reaches_the_parent_with_its_message(tmp_path):
    with ForkedTraceWriter() as writer:
        wait = writer.send(finished_run(Unequal()), tmp_path / "trace.rrd")
        with pytest.raises(TraceWriterError, match="signal 'q' has 2 rows, 't' has 3"):
            wait()
    assert not list(tmp_path.iterdir())  # no trace.rrd, not even a partial one


def test_a_writer_never_sent_a_run_is_ended():
    with ForkedTraceWriter() as writer:
        pid = writer._child.pid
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
