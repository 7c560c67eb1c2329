"""A long trace goes to Rerun a chunk of periods at a time, a spilled one read from its file (in the
forked writer through the file's descriptor): the recording holds the same samples, arm and styles
as one sent whole."""

from __future__ import annotations

import numpy as np
import pytest

import core.trace
import sofntsm.rerun_log
from controller.two_link import TwoLinkArm
from core.trace import Trace
from sofntsm.rerun_log import log_run
from sofntsm.trace_writer import FORK_AVAILABLE, ForkedTraceWriter
from tests.rerun.rrd import entity_rows, scalar_series, static_components
from tests.rerun.test_rerun_log import expected_ns, synthetic_trace
from tests.rerun.test_trace_writer import finished_run

ARM = TwoLinkArm.paper_nominal()


def spilled_copy(trace: Trace, folder) -> Trace:
    copy = Trace(trace.n_steps, memory_budget_bytes=0, spill_folder=folder)
    for k in range(trace.length):
        copy.record(k, {name: trace[name][k] for name in trace.names()})
    assert copy.spilled
    return copy


@pytest.fixture
def small_chunks(monkeypatch):
    """Spill blocks of 50 periods; set_chunks(64) sends chunks of 64 from then on."""
    monkeypatch.setattr(core.trace, "SPILL_BLOCK_ROWS", 50)
    return lambda rows: monkeypatch.setattr(sofntsm.rerun_log, "_ROWS_PER_CHUNK", rows)


def assert_same_recording(whole, chunked, trace):
    for entity, signal, column in (("/tau/2", "tau", 1), ("/q/1", "q", 0), ("/v_hat/0", "v_hat", 0)):
        t_ns, values = scalar_series(chunked, entity)
        np.testing.assert_array_equal(t_ns, expected_ns(trace["t"]))
        np.testing.assert_array_equal(values, trace[signal][:, column])
    for pose in ("actual", "desired"):
        a, b = entity_rows(whole, f"/arm/{pose}"), entity_rows(chunked, f"/arm/{pose}")
        assert a["sim_time"] == b["sim_time"] and len(a["sim_time"]) == trace.length
        np.testing.assert_array_equal(np.array(a["LineStrips2D:strips"], dtype=object).tolist(),
                                      np.array(b["LineStrips2D:strips"], dtype=object).tolist())
        assert static_components(whole, f"/arm/{pose}") == static_components(chunked, f"/arm/{pose}")
    assert static_components(whole, "/q/1") == static_components(chunked, "/q/1")


def test_a_spilled_trace_sent_in_chunks_is_recorded_as_one_sent_whole(tmp_path, small_chunks):
    trace = synthetic_trace(seed=21, n=200)
    log_run(trace.signals, to=tmp_path / "whole.rrd", arm=ARM.joint_positions)
    small_chunks(64)  # 4 chunks, the last of 8 periods
    log_run(spilled_copy(trace, tmp_path), to=tmp_path / "chunked.rrd", arm=ARM.joint_positions)
    assert_same_recording(tmp_path / "whole.rrd", tmp_path / "chunked.rrd", trace)


@pytest.mark.skipif(not FORK_AVAILABLE, reason="no os.fork on this platform")
def test_the_forked_writer_reads_a_spilled_trace_from_its_file(tmp_path, small_chunks):
    trace = synthetic_trace(seed=22, n=150)
    log_run(trace.signals, to=tmp_path / "whole.rrd", arm=ARM.joint_positions)
    spilled = spilled_copy(trace, tmp_path)
    small_chunks(64)
    with ForkedTraceWriter() as writer:
        writer.send(finished_run(spilled), tmp_path / "chunked.rrd")()
    assert_same_recording(tmp_path / "whole.rrd", tmp_path / "chunked.rrd", trace)


@pytest.mark.skipif(not FORK_AVAILABLE, reason="no os.fork on this platform")
def test_a_comparisons_spilled_traces_go_to_the_forked_writer_without_their_rows(tmp_path, small_chunks,
                                                                                  monkeypatch):
    """Each controller's spilled trace goes as a run's does (its file's descriptor, the rows read
    by the child a chunk at a time): what is pickled does not grow with the traces' length, and the
    recording holds every controller's samples."""
    import multiprocessing.connection

    from sofntsm.rerun_log import log_comparison

    traces = {"sofntsm": synthetic_trace(seed=23, n=3000), "mobayen": synthetic_trace(seed=24, n=3000)}
    sent = []
    send_bytes = multiprocessing.connection.Connection.send_bytes
    monkeypatch.setattr(multiprocessing.connection.Connection, "send_bytes",
                        lambda self, data, *args: sent.append(len(data)) or send_bytes(self, data, *args))
    runs = {name: finished_run(spilled_copy(trace, tmp_path)) for name, trace in traces.items()}
    for name, run in runs.items():
        run.controller = name
    small_chunks(512)
    with ForkedTraceWriter() as writer:
        writer.send_comparison(runs, tmp_path / "chunked.rrd")()
    rows_bytes = sum(trace.nbytes for trace in traces.values())  # 2 x 3000 periods x their floats
    assert max(sent) < rows_bytes / 20, (sent, rows_bytes)
    log_comparison({name: (trace.signals, []) for name, trace in traces.items()}, tmp_path / "whole.rrd",
                   arm=ARM.joint_positions)
    for name, trace in traces.items():
        for entity, signal, column in (("tau/2", "tau", 1), ("q/1", "q", 0)):
            for recording in ("whole.rrd", "chunked.rrd"):
                t_ns, values = scalar_series(tmp_path / recording, f"/{name}/{entity}")
                np.testing.assert_array_equal(t_ns, expected_ns(trace["t"]))
                np.testing.assert_array_equal(values, trace[signal][:, column])
