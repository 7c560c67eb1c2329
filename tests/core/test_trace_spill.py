"""A trace above its memory budget spills to an unlinked file and reads back the same: the same
signals, trace.csv byte for byte, trace.npz, metrics; its memory is one block; a killed process
leaves no file."""

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import core.metrics
import core.trace
from core.metrics import trace_metrics
from core.trace import Trace

LAYOUT = {"t": (), "q": (2,), "q_desired": (2,), "tau": (2,), "tau_applied": (2,), "v_hat": (3,)}
WIDTH = 12


def rows(n, seed=5):
    rng = np.random.default_rng(seed)
    values = rng.normal(size=(n, WIDTH))
    values[:, 0] = np.arange(n) * 1e-3
    return values.tolist()


@pytest.fixture
def small_blocks(monkeypatch):
    """Blocks, chunks and CSV chunks of a few rows, none dividing the others, so every boundary is crossed."""
    monkeypatch.setattr(core.trace, "SPILL_BLOCK_ROWS", 7)
    monkeypatch.setattr(core.trace, "_CSV_ROWS_PER_CHUNK", 5)
    monkeypatch.setattr(core.trace, "_NPZ_ROWS_PER_CHUNK", 11)
    monkeypatch.setattr(core.metrics, "_ROWS_PER_CHUNK", 13)


def recorded(n_steps, n_rows, budget, folder):
    trace = Trace(n_steps, memory_budget_bytes=budget, spill_folder=folder)
    trace.declare(LAYOUT)
    for k, row in enumerate(rows(n_rows)):
        trace.record_row(k, row)
    return trace


def test_a_trace_over_its_budget_holds_one_block_and_reads_back_the_same(small_blocks, tmp_path):
    in_memory, spilled = recorded(100, 60, 10**9, tmp_path), recorded(100, 60, 100 * WIDTH * 8 - 1, tmp_path)
    assert not in_memory.spilled and spilled.spilled and spilled.nbytes == 7 * WIDTH * 8
    assert in_memory.names() == spilled.names() and spilled.length == 60
    for name in LAYOUT:
        assert np.array_equal(in_memory[name], spilled[name]) and in_memory[name].shape == spilled[name].shape
    for chunk_a, chunk_b in zip(in_memory.chunks(9, ["q", "t"], overlap=1), spilled.chunks(9, ["q", "t"], overlap=1)):
        assert chunk_a.keys() == chunk_b.keys() == {"q", "t"}
        assert all(np.array_equal(chunk_a[name], chunk_b[name]) for name in chunk_a)
    assert [len(chunk["t"]) for chunk in spilled.chunks(9, overlap=1)] == [9] + [10] * 5 + [7]


def test_the_spilled_outputs_are_those_of_the_trace_in_memory_byte_for_byte(small_blocks, tmp_path):
    in_memory, spilled = recorded(100, 60, 10**9, tmp_path), recorded(100, 60, 0, tmp_path)
    for trace, name in ((in_memory, "memory"), (spilled, "spilled")):
        trace.write_csv(tmp_path / f"{name}.csv")
        trace.write_npz(tmp_path / f"{name}.npz")
    assert (tmp_path / "memory.csv").read_bytes() == (tmp_path / "spilled.csv").read_bytes()
    assert (tmp_path / "memory.csv").read_text().splitlines()[0] == (
        "t,q1,q2,q_desired1,q_desired2,tau1,tau2,tau_applied1,tau_applied2,v_hat1,v_hat2,v_hat3")
    with np.load(tmp_path / "memory.npz") as a, np.load(tmp_path / "spilled.npz") as b:
        assert a.files == b.files == list(LAYOUT)
        assert all(a[name].shape == in_memory[name].shape and np.array_equal(a[name], b[name]) for name in a.files)
    assert trace_metrics(in_memory, rms_window_s=0.02) == trace_metrics(spilled, rms_window_s=0.02)


def test_the_npz_is_what_numpy_savez_writes(tmp_path):
    trace = recorded(30, 30, 10**9, tmp_path)
    trace.write_npz(tmp_path / "ours.npz")
    np.savez(tmp_path / "numpy.npz", **trace.signals)
    with np.load(tmp_path / "ours.npz") as ours, np.load(tmp_path / "numpy.npz") as theirs:
        assert ours.files == theirs.files
        assert all(ours[name].tobytes() == theirs[name].tobytes() and ours[name].shape == theirs[name].shape
                   for name in ours.files)


def test_metrics_over_many_chunks_are_those_of_one_within_rounding(small_blocks, tmp_path):
    trace = recorded(100, 60, 0, tmp_path)
    chunked = trace_metrics(trace)
    core.metrics._ROWS_PER_CHUNK = 1000
    whole = trace_metrics(trace)
    for a, b in zip(chunked.joints, whole.joints):
        assert a.peak_torque_nm == b.peak_torque_nm and a.final_error_rad == b.final_error_rad
        assert a.iae == pytest.approx(b.iae, rel=1e-13) and a.chattering_nm_per_s == pytest.approx(
            b.chattering_nm_per_s, rel=1e-13)


def test_signals_added_late_by_name_are_nan_before_in_the_spill_file_too(small_blocks, tmp_path):
    traces = [Trace(40, memory_budget_bytes=budget, spill_folder=tmp_path) for budget in (10**9, 40 * 8 * 2)]
    for trace in traces:  # 1 column fits the budget, 3 do not: spilled at period 10, widened again at 20
        for k in range(30):
            values = {"t": k * 0.1}
            if k >= 10:
                values["x"] = np.array([k, -k], dtype=float)
            if k >= 20:
                values["y"] = 2.0 * k
            trace.record(k, values)
    in_memory, spilled = traces
    assert not in_memory.spilled and spilled.spilled
    for name in ("t", "x", "y"):
        assert np.array_equal(in_memory[name], spilled[name], equal_nan=True)
    assert np.isnan(spilled["y"][:20]).all() and spilled["x"][25].tolist() == [25.0, -25.0]


def test_a_spill_file_has_no_name_and_a_killed_run_leaves_nothing(tmp_path):
    folder = tmp_path / "spill"
    folder.mkdir()
    script = textwrap.dedent(f"""
        import os, signal, sys
        sys.path.insert(0, {str(Path(__file__).resolve().parents[2])!r})
        from core.trace import Trace
        trace = Trace(10**6, memory_budget_bytes=0, spill_folder={str(folder)!r})
        trace.declare({{"t": (), "q": (2,)}})
        for k in range(20000):
            trace.record_row(k, [k, 1.0, 2.0])
        open_files = []
        for fd in os.listdir("/proc/self/fd"):
            try:
                open_files.append(os.readlink(f"/proc/self/fd/{{fd}}"))
            except OSError:  # the listing's own descriptor, closed by now
                pass
        print([path for path in open_files if path.startswith({str(folder)!r})], os.listdir({str(folder)!r}), sep=";", flush=True)
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert done.returncode == -signal.SIGKILL, done.stderr
    open_in_folder, listed = (eval(part) for part in done.stdout.split(";"))
    assert len(open_in_folder) == 1 and open_in_folder[0].endswith("(deleted)")  # the spill file, open, unnamed
    assert listed == [] and os.listdir(folder) == []


_GROWTH_SCRIPT = """
import sys
sys.path.insert(0, {root!r})
from pathlib import Path
from core.metrics import trace_metrics
from core.trace import Trace
LAYOUT = {layout!r}
n, budget, folder = int(sys.argv[1]), int(sys.argv[2]), Path(sys.argv[3])
trace = Trace(n, memory_budget_bytes=budget, spill_folder=folder)
trace.declare(LAYOUT)
row = [0.5] * {width}
for k in range(n):
    row[0] = k * 1e-3
    trace.record_row(k, row)
trace_metrics(trace)
trace.write_csv(folder / "trace.csv")
trace.write_npz(folder / "trace.npz")
with open("/proc/self/status") as status:  # the peak resident set, every kind of page
    print(next(int(line.split()[1]) * 1024 for line in status if line.startswith("VmHWM:")))
"""


def peak_rss_bytes(n, budget, folder):
    script = _GROWTH_SCRIPT.format(root=str(Path(__file__).resolve().parents[2]), layout=LAYOUT, width=WIDTH)
    done = subprocess.run([sys.executable, "-c", script, str(n), str(budget), str(folder)], capture_output=True,
                          text=True, check=True)
    return int(done.stdout)


def test_a_spilled_trace_does_not_grow_in_memory_with_its_length(tmp_path):
    short, long = 100_000, 400_000  # both longer than a chunk of the metrics and of trace.npz
    trace_growth = (long - short) * WIDTH * 8  # 29 MB: what a trace in memory grows by
    in_memory = peak_rss_bytes(long, 10**10, tmp_path) - peak_rss_bytes(short, 10**10, tmp_path)
    spilled = peak_rss_bytes(long, 0, tmp_path) - peak_rss_bytes(short, 0, tmp_path)
    assert in_memory > 0.9 * trace_growth  # the measurement sees a trace's growth where there is one
    assert spilled < 0.2 * trace_growth, f"{spilled / 1e6:.1f} MB more for {trace_growth / 1e6:.1f} MB more trace"
