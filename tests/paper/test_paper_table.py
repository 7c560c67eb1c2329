"""`sofntsm compare --paper`: Table 4 beside the project's values with the relative difference, in
the printed table and in the comparison's Markdown report."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from core.metrics import JointMetrics, RunMetrics
from sofntsm.paper_table import format_side_by_side, format_side_by_side_markdown, report_lines
from sofntsm.report import read_runs

PAPER = Path(__file__).parents[2] / "scenarios" / "paper.toml"


def sofntsm(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sofntsm.cli", *args], capture_output=True, text=True, timeout=300)


def run_metrics(iae, itae, isv) -> RunMetrics:
    return RunMetrics(tuple(JointMetrics(a, b, c, peak_torque_nm=0.0, final_error_rad=0.0, chattering_nm_per_s=0.0)
                            for a, b, c in zip(iae, itae, isv)))


def row(text: str, controller: str, index: str) -> list[str]:
    line = next(line for line in text.splitlines() if line.startswith(controller) and index in line)
    return line.split(index, 1)[1].split()


def test_each_value_stands_beside_the_papers_with_the_relative_difference():
    # SOFNTSM's Table 4 row is IAE 0.1254 / 0.0720, ISV 705 / 825: 10 % over, 50 % under, equal
    table = {"sofntsm": run_metrics((0.13794, 0.036), (0.0293, 0.0156), (705.0, 825.0)),
             "mobayen": run_metrics((0.1394, 0.1119), (0.0626, 0.058), (921.0, 656.0 * 3))}
    text = format_side_by_side(table)
    assert row(text, "sofntsm", "IAE (rad·s)") == ["0.13794", "0.1254", "+10.0", "%", "0.036", "0.072", "-50.0", "%"]
    assert row(text, "sofntsm", "ISV (N²·m²·s)") == ["705", "705", "+0.0", "%", "825", "825", "+0.0", "%"]
    assert row(text, "mobayen", "ISV (N²·m²·s)")[-2:] == ["+200.0", "%"]
    assert "tf = 5 s" in text.splitlines()[0]


def test_a_controller_the_paper_did_not_run_gets_no_paper_value():
    text = format_side_by_side({"computed_torque": run_metrics((1.0, 2.0), (1.0, 2.0), (1.0, 2.0))})
    assert row(text, "computed_torque", "IAE (rad·s)") == ["1", "—", "—", "2", "—", "—"]


def test_another_run_length_is_flagged_as_not_like_for_like():
    table = {"sofntsm": run_metrics((0.1, 0.1), (0.1, 0.1), (1.0, 1.0))}
    assert "tf = 10 s here" in format_side_by_side(table, duration_s=10.0)
    assert "here" not in format_side_by_side(table, duration_s=5.0)
    markdown = format_side_by_side_markdown(table, {"sofntsm": "clamped"}, duration_s=10.0)
    assert "| sofntsm [1] | IAE (rad·s) | 0.1 | 0.1254 | -20.3 % |" in markdown
    assert "[1] sofntsm: clamped" in markdown and "tf = 10 s here" in markdown


def test_compare_paper_prints_the_side_by_side_and_the_report_shows_it(tmp_path):
    out = tmp_path / "cmp"
    result = sofntsm("compare", str(PAPER), "--paper", "--bus", "direct", "--duration", "0.3", "--rerun", "none",
                     "--out", str(out))
    assert result.returncode == 0, result.stderr
    for name, paper_iae in (("sofntsm", 0.1254), ("boukattaya", 0.2021), ("mobayen", 0.1394)):
        iae = json.loads((out / name / "metrics.json").read_text())["metrics"]["iae"]["joint1"]
        cells = row(result.stdout, name, "IAE (rad·s)")
        assert float(cells[0]) == pytest.approx(iae, rel=1e-4) and float(cells[1]) == paper_iae
        assert float(cells[2]) == pytest.approx(100 * (iae - paper_iae) / paper_iae, abs=0.05)
    # what `sofntsm report` puts in the folder's report.md (drawing its figures takes a minute: not here)
    report = "\n".join(report_lines(out, read_runs(out)))
    assert "## The paper's Table 4 beside these runs" in report
    assert "| boukattaya | ITAE (rad·s²) |" in report and "| 0.0735 |" in report and "tf = 0.3 s here" in report

    # the same folder compared again without --paper: its report no longer claims the paper's table
    assert sofntsm("compare", str(PAPER), "--bus", "direct", "--duration", "0.3", "--rerun", "none",
                   "--controllers", "sofntsm", "--out", str(out)).returncode == 0
    assert report_lines(out, read_runs(out)) == []
