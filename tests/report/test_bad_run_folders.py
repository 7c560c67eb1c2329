"""`sofntsm report` on a run folder it cannot read: exit 2 and one line naming the file and the
problem, never a traceback; generated from a good folder by damaging one of its files."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.report.test_report import make_run_dir, metrics_table

EXIT_OK, EXIT_BAD_INPUT = 0, 2


def _truncate(path: Path, keep: float) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])


def _csv_only(folder: Path) -> None:
    (folder / "trace.npz").unlink()


def _text_cell(folder: Path) -> None:
    _csv_only(folder)
    lines = (folder / "trace.csv").read_text().splitlines()
    cells = lines[5].split(",")
    cells[2] = "abc"
    lines[5] = ",".join(cells)
    (folder / "trace.csv").write_text("\n".join(lines) + "\n")


def _csv_truncated(folder: Path) -> None:
    _csv_only(folder)
    _truncate(folder / "trace.csv", 0.5)


def _npz_array(folder: Path) -> None:
    with open(folder / "trace.npz", "wb") as out:
        np.save(out, np.arange(3.0))


def _npz_unequal(folder: Path) -> None:
    np.savez(folder / "trace.npz", t=np.arange(5.0), q=np.zeros((4, 2)))


def _npz_text(folder: Path) -> None:
    np.savez(folder / "trace.npz", t=np.arange(5.0), q=np.array(["a"] * 5))


def _summary(text: str):
    return lambda folder: (folder / "metrics.json").write_text(text)


def _summary_edit(**changes):
    def edit(folder: Path) -> None:
        summary = json.loads((folder / "metrics.json").read_text())
        summary.update(changes)
        (folder / "metrics.json").write_text(json.dumps(summary))
    return edit


DAMAGE = {  # what is done to the folder: (the file named, a word of the problem)
    "npz-truncated": (lambda f: _truncate(f / "trace.npz", 0.6), "trace.npz", "not a readable trace"),
    "npz-empty": (lambda f: _truncate(f / "trace.npz", 0), "trace.npz", "not a readable trace"),
    "npz-plain-array": (_npz_array, "trace.npz", "not a trace of named signals"),
    "npz-unequal-lengths": (_npz_unequal, "trace.npz", "not 5 rows"),
    "npz-text-signal": (_npz_text, "trace.npz", "not numeric"),
    "npz-no-periods": (lambda f: np.savez(f / "trace.npz", t=np.zeros(0)), "trace.npz", "no periods"),
    "csv-truncated": (_csv_truncated, "trace.csv", "a truncated file?"),
    "csv-empty": (lambda f: (_csv_only(f), (f / "trace.csv").write_text("")), "trace.csv", "empty"),
    "csv-header-only": (lambda f: (_csv_only(f), (f / "trace.csv").write_text("t,q1\n")), "trace.csv", "no periods"),
    "csv-text-cell": (_text_cell, "trace.csv", "line 6, column"),
    "csv-binary": (lambda f: (_csv_only(f), (f / "trace.csv").write_bytes(b"\xff\xfe\x00t")), "trace.csv",
                   "not a readable trace"),
    "json-empty": (_summary(""), "metrics.json", "empty"),
    "json-corrupt": (_summary('{"controller": "sofntsm", '), "metrics.json", "not JSON"),
    "json-list": (_summary("[1,2]"), "metrics.json", "not a JSON object but a list"),
    "json-events-text": (_summary_edit(events="none"), "metrics.json", "events"),
    "json-event-shape": (_summary_edit(events=[1]), "metrics.json", "events[0]"),
    "json-metrics-text": (_summary_edit(metrics={"iae": "big"}), "metrics.json", "metrics.iae"),
    "json-controller-path": (_summary_edit(controller="../../elsewhere"), "metrics.json", "controller"),
    "json-duration-text": (_summary_edit(duration_s="long"), "metrics.json", "duration_s"),
    "no-trace": (lambda f: ((f / "trace.npz").unlink(), (f / "trace.csv").unlink()), "", "no trace"),
}


def report(folder: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sofntsm.cli", "report", str(folder), "--out", str(folder / "rep")],
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("comparison", [False, True], ids=["run", "comparison"])
@pytest.mark.parametrize("damage", list(DAMAGE))
def test_a_damaged_run_folder_is_one_line_and_exit_2(tmp_path, damage, comparison):
    spoil, file, problem = DAMAGE[damage]
    run_dir = tmp_path / "cmp" / "sofntsm" if comparison else tmp_path / "run"
    make_run_dir(run_dir, "sofntsm", seed=1, metrics=metrics_table(np.random.default_rng(1)))
    if comparison:
        make_run_dir(tmp_path / "cmp" / "mobayen", "mobayen", seed=2, metrics=metrics_table(np.random.default_rng(2)))
    spoil(run_dir)
    result = report(run_dir.parent if comparison else run_dir)
    assert result.returncode == EXIT_BAD_INPUT, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(f"sofntsm report: {run_dir / file if file else run_dir}: ")
    assert problem in lines[0]


def test_the_undamaged_folder_reports(tmp_path):
    make_run_dir(tmp_path / "run", "sofntsm", seed=1, metrics=metrics_table(np.random.default_rng(1)))
    assert report(tmp_path / "run").returncode == EXIT_OK
