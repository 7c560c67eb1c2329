"""core.trace.Trace keeps every signal in one float64 array of n_steps rows: recorded by name or as a
flat row, the same values; nothing per period besides its row."""

import sys

import numpy as np
import pytest

from core.trace import Trace

LAYOUT = {"t": (), "q": (2,), "v_hat": (3,)}


def rows(n):
    rng = np.random.default_rng(3)
    return [[k * 1e-3, *rng.normal(size=5).tolist()] for k in range(n)]


def by_name(row):
    return {"t": row[0], "q": np.array(row[1:3]), "v_hat": np.array(row[3:6])}


def test_the_array_is_allocated_once_for_exactly_n_steps_rows():
    trace = Trace(7)
    trace.declare(LAYOUT)
    assert trace.nbytes == 7 * 6 * 8
    for k, row in enumerate(rows(4)):  # a run stopping early keeps what it recorded
        trace.record_row(k, row)
    assert trace.nbytes == 7 * 6 * 8 and trace.length == 4 and trace["q"].shape == (4, 2)


def test_a_flat_row_and_a_mapping_record_the_same_values():
    flat, named = Trace(5), Trace(5)
    flat.declare(LAYOUT)
    for k, row in enumerate(rows(5)):
        flat.record_row(k, row)
        named.record(k, by_name(row))
    assert flat.names() == named.names() == ["t", "q", "v_hat"]
    for name in LAYOUT:
        assert flat[name].tobytes() == named[name].tobytes()
    assert flat["t"].shape == (5,) and flat["v_hat"].shape == (5, 3)


def test_no_period_keeps_a_python_object():
    trace = Trace(3)
    trace.declare(LAYOUT)
    row, values = rows(1)[0], by_name(rows(1)[0])
    counts = sys.getrefcount(row), sys.getrefcount(values), sys.getrefcount(values["q"])
    trace.record_row(0, row)
    trace.record(1, values)
    assert (sys.getrefcount(row), sys.getrefcount(values), sys.getrefcount(values["q"])) == counts


def test_a_name_seen_late_or_missing_is_nan_there():
    trace = Trace(3)
    trace.record(0, {"t": 0.0})
    trace.record(1, {"t": 1.0, "x": np.array([2.0, 3.0])})
    trace.record(2, {"x": np.array([4.0, 5.0])})
    assert np.isnan(trace["x"][0]).all() and trace["x"][1:].tolist() == [[2.0, 3.0], [4.0, 5.0]]
    assert trace["t"][:2].tolist() == [0.0, 1.0] and np.isnan(trace["t"][2])


@pytest.mark.parametrize("record", [
    lambda trace: trace.record(1, {"t": 1.0, "q": np.zeros(3), "v_hat": np.zeros(3)}),  # q changed its size
    lambda trace: trace.record_row(1, [1.0, 2.0]),  # too few values
    lambda trace: trace.record_row(2, rows(1)[0]),  # a period skipped
    lambda trace: trace.record(0, by_name(rows(1)[0])),  # a period again
])
def test_a_period_that_does_not_fit_is_refused(record):
    trace = Trace(3)
    trace.declare(LAYOUT)
    trace.record_row(0, rows(1)[0])
    with pytest.raises(ValueError):
        record(trace)
    assert trace.length == 1


def test_no_more_periods_than_planned():
    trace = Trace(1)
    trace.declare(LAYOUT)
    trace.record_row(0, rows(1)[0])
    with pytest.raises(ValueError, match="trace of 1 periods"):
        trace.record_row(1, rows(1)[0])


def test_the_csv_written_in_chunks_is_the_whole_table(tmp_path, monkeypatch):
    monkeypatch.setattr("core.trace._CSV_ROWS_PER_CHUNK", 2)
    trace = Trace(5)
    trace.declare(LAYOUT)
    for k, row in enumerate(rows(5)):
        trace.record_row(k, row)
    trace.write_csv(tmp_path / "trace.csv")
    lines = (tmp_path / "trace.csv").read_text().splitlines()
    assert lines[0] == "t,q1,q2,v_hat1,v_hat2,v_hat3"
    assert [[float(x) for x in line.split(",")] for line in lines[1:]] == rows(5)
