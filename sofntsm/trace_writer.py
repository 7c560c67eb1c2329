"""Writing a run's trace.rrd in a child process, so that neither importing rerun (about 0.4 s) nor
encoding the recording adds to a run's wall time: the child is forked from the CLI once the project
is imported, imports rerun while the run computes, and writes the .rrd while the parent writes the
CSV.

Forked rather than started afresh: a fresh interpreter would import numpy and the rest again, and
two processes importing at once slow each other down (measured here: a fresh child cost a
`sofntsm run --bus direct` +13 %, a forked one +5 %). One multiprocessing Process of the "fork"
context and a Pipe (rather than a one-worker ProcessPoolExecutor, which cannot end a worker in the
middle of a job before Python 3.14). POSIX only; FORK_AVAILABLE says whether this platform has it.

A long run's trace, spilled to an unlinked file (core.trace), goes over as the Trace without its rows
and the file's descriptor after it (multiprocessing.reduction.send_handle over the Pipe's socket):
the child reads the rows from the file a chunk at a time, so neither process copies them. So do
the traces of a comparison, each: what the job pickles is bounded by the traces' memory budget (one
in memory per controller at most), not by the run's duration."""

from __future__ import annotations

import contextlib
import multiprocessing
import multiprocessing.reduction
import pickle
import signal
import threading
from collections.abc import Callable, Sequence
from pathlib import Path

from sofntsm.cli_common import imports_uncollected

FORK_AVAILABLE = "fork" in multiprocessing.get_all_start_methods()


def trace_writer(traced: bool, target: str | None, mode: str) -> "contextlib.AbstractContextManager":
    """A ForkedTraceWriter, as a context, for a run whose trace goes to an .rrd file (target None:
    the default in the output folder), forked before the run so that it imports rerun while the run
    computes. A null context (None) where the caller writes the trace in its own process: beside a
    real-time run (its wall time is the clock's anyway, and a busy neighbour costs it deadlines), to
    a viewer, or where there is no fork; and when there is no trace at all (traced False)."""
    from sofntsm.rerun_sink import is_viewer

    forked = traced and not is_viewer(target or "") and mode != "realtime" and FORK_AVAILABLE
    return ForkedTraceWriter() if forked else contextlib.nullcontext()


def trace_extra_writer(target: str | None, background: "ForkedTraceWriter | None"):
    """sofntsm.run.write_run_dir's extra writer for a run's trace: to `target` (an .rrd path or a
    viewer), or trace.rrd in the run folder (target None); by the forked child if there is one, else
    in this process (started before the CSV, finished after it)."""
    def write(run, folder: Path):
        to = Path(folder) / "trace.rrd" if target is None else target
        if background is not None:
            return background.send(run, Path(to))
        from sofntsm.rerun_log import start_run_trace

        return start_run_trace(run, to)

    return write


def job_traces(kind: str, arguments: dict) -> list:
    """The traces a job's arguments hold (sofntsm.rerun_jobs): a run's one, a comparison's in its
    controllers' order; each a core.trace.Trace (spilled: it goes without its rows) or its signals."""
    return [arguments["trace"]] if kind == "run" else [trace for trace, _ in arguments["runs"].values()]


class TraceWriterError(RuntimeError):
    """The child process could not write the trace; the message is its own."""


class ForkedTraceWriter:
    """Fork it before the run starts threads of its own (the bus's, the progress bar's): the child
    takes nothing but this process's imports. send() the finished run, call what it returns before
    the run folder is published; leave the `with` block (or cancel()) in any case."""

    def __init__(self) -> None:
        self._jobs, child_end = multiprocessing.Pipe()
        self._child = multiprocessing.get_context("fork").Process(
            target=_write_trace, args=(child_end,), name="trace-writer", daemon=True)
        self._child.start()
        child_end.close()
        self._feeder: threading.Thread | None = None
        self._to: Path | None = None

    def send(self, run, to: Path) -> Callable[[], None]:
        """Hand a CompletedRun to the child, to be written to the .rrd path `to` (sofntsm.rerun_log's
        log_run); returns at once, with wait (what sofntsm.run.write_run_dir's extra writers
        return). A run without a single period has nothing to record: the child is told to stop."""
        from sofntsm.rerun_jobs import run_recording

        if run.result.trace.length == 0:
            return self._send(None, None)
        return self._send(to, ("run", run_recording(run, str(to))))

    def send_comparison(self, runs, to: Path) -> Callable[[], None]:
        """The controllers' CompletedRuns of one scenario as one recording at `to` (log_comparison),
        each spilled trace as a single run's goes: without its rows, read by the child from its file."""
        from sofntsm.rerun_jobs import comparison_recording

        return self._send(to, ("comparison", comparison_recording(runs, str(to))))

    def _send(self, to: Path | None, job: tuple[str, dict] | None) -> Callable[[], None]:
        """job: (kind, arguments); the descriptors of the spilled traces among its arguments are sent
        after it, in the order of job_traces, the job saying which of them they are."""
        self._to = None if to is None else Path(to)
        traces = [] if job is None else job_traces(*job)
        spilled = [k for k, trace in enumerate(traces) if getattr(trace, "spilled", False)]
        spill_fds = [traces[k].spill_fileno() for k in spilled]
        job = None if job is None else (*job, spilled)
        try:  # the nominal model goes along to draw the arm in the child, if it pickles
            payload = pickle.dumps(job, protocol=pickle.HIGHEST_PROTOCOL)
        except (pickle.PicklingError, TypeError, AttributeError):
            from sofntsm.rerun_log import with_arm_poses

            payload = pickle.dumps((job[0], with_arm_poses(*job[:2]), job[2]), protocol=pickle.HIGHEST_PROTOCOL)
        # From a thread: the child may still be importing rerun, and a pipe holds 64 kB of the ~2 MB job
        self._feeder = threading.Thread(target=self._feed, args=(payload, spill_fds), name="trace-writer-feed",
                                        daemon=True)
        self._feeder.start()
        return self.wait

    def _feed(self, payload: bytes, spill_fds: Sequence[int] = ()) -> None:
        with contextlib.suppress(OSError):  # the child is gone: wait() reports what it said
            self._jobs.send_bytes(payload)
            for fd in spill_fds:
                multiprocessing.reduction.send_handle(self._jobs, fd, self._child.pid)

    def wait(self) -> None:
        """Until the child has written the trace; TraceWriterError with its message if it could not."""
        if self._feeder is None:
            self._feed(pickle.dumps(None))  # nothing sent: the child stops
        else:
            self._feeder.join()
        try:
            error = self._jobs.recv()
        except EOFError:  # it ended without a word
            error = "the writer ended without a word"
        self._child.join()
        if error is not None:
            raise TraceWriterError(f"writing the Rerun trace failed: {error}")

    def cancel(self) -> None:
        """End the child if it still runs (the run failed before its trace was written), and remove
        what it had begun writing; the child was started here, so it is ours to end."""
        if self._child.exitcode is None:
            self._child.kill()
            self._child.join()
            if self._to is not None:
                from sofntsm.rerun_sink import partial_path

                partial_path(self._to).unlink(missing_ok=True)
        if self._feeder is not None:
            self._feeder.join()
        self._jobs.close()
        self._child.close()

    def __enter__(self) -> "ForkedTraceWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.cancel()


def _write_trace(jobs) -> None:
    """The child's work: import rerun (what overlaps the parent's run), then log the job it is sent
    and answer None, or the failure's message (the parent owns the run folder and reports it)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)  # Ctrl-C ends it, no traceback
    try:
        # as the parser's imports: without the collector (some 80 collections of rerun's import), then frozen
        with imports_uncollected():
            import numpy.ma  # noqa: F401  (pyarrow looks it up on its first numpy array: imported while waiting)
            import rerun  # noqa: F401

            from sofntsm.rerun_log import log_comparison, log_run

        job = pickle.loads(jobs.recv_bytes())
        if job is not None:
            kind, arguments, spilled = job
            traces = job_traces(kind, arguments)
            for k in spilled:
                traces[k].attach_spill(multiprocessing.reduction.recv_handle(jobs))
            {"run": log_run, "comparison": log_comparison}[kind](**arguments)
        answer = None
    except EOFError:  # the parent went away before sending
        return
    except BaseException as error:
        answer = f"{type(error).__name__}: {error}"
    with contextlib.suppress(OSError):
        jobs.send(answer)
