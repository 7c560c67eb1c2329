"""A comparison whose runs were clamped or safe-stopped says so in its table: a mark beside the
controller and a footnote with the count or the reason."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from core.metrics import JointMetrics, RunMetrics, format_markdown_table, format_table
from sofntsm.report import metrics_tables, read_runs
from sofntsm.table_marks import comparison_marks, run_note

PAPER = (Path(__file__).parents[2] / "scenarios" / "paper.toml").resolve()


def metrics(value: float) -> RunMetrics:
    joint = JointMetrics(value, value, value, peak_torque_nm=0.0, final_error_rad=0.0, chattering_nm_per_s=0.0)
    return RunMetrics((joint, joint))


def sofntsm(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sofntsm.cli", *args], capture_output=True, text=True, timeout=300)


def test_a_marked_controller_gets_a_numbered_mark_and_its_footnote_in_both_tables():
    table = {"sofntsm": metrics(1.0), "mobayen": metrics(2.0), "boukattaya": metrics(3.0)}
    marks = {"mobayen": "clamped 7 times", "boukattaya": "stopped"}
    for text in (format_table(table, marks), format_markdown_table(table, marks=marks)):
        rows = [line for line in text.splitlines() if "sofntsm" in line or "mobayen" in line or "boukattaya" in line]
        assert "[" not in rows[0]  # sofntsm: unmarked
        assert "mobayen [1]" in rows[1] and "boukattaya [2]" in rows[2]
        assert "[1] mobayen: clamped 7 times" in text and "[2] boukattaya: stopped" in text


def test_no_marks_leave_the_tables_as_they_were():
    table = {"sofntsm": metrics(1.0)}
    assert format_table(table, {}) == format_table(table)
    assert format_markdown_table(table, marks={}) == format_markdown_table(table)
    assert "[1]" not in format_table(table)


def test_a_note_for_a_controller_without_a_row_is_still_printed():
    text = format_table({"sofntsm": metrics(1.0)}, {"mobayen": "ended in its safe state"})
    assert "mobayen (no row): ended in its safe state" in text


def test_run_note_names_the_clamp_count_and_the_stop_reason():
    clean = {"clamped_commands": 0, "safe_stop": None, "duration_s": 5.0, "period_s": 1e-3}
    assert run_note(clean) is None
    assert "in 81 of 5000 periods" in run_note({**clean, "clamped_commands": 81})
    assert "(ISV is of the applied torque)" in run_note({**clean, "clamped_commands": 1, "isv_signal": "tau_applied"})
    assert "(ISV is of the commanded torque)" in run_note({**clean, "clamped_commands": 1, "isv_signal": "tau"})
    stopped = run_note({**clean, "safe_stop": "t = 0.1 s: heartbeat lost"})
    assert "safe state" in stopped and "heartbeat lost" in stopped
    assert comparison_marks({"a": clean, "b": {**clean, "clamped_commands": 1}}).keys() == {"b"}


def test_compare_marks_a_clamped_run_with_its_count(tmp_path):
    scenario = tmp_path / "limited.toml"
    scenario.write_text(f'include = "{PAPER}"\n[hardware]\ntorque_limit_nm = [20.0, 8.0]\n')
    out = tmp_path / "cmp"
    result = sofntsm("compare", str(scenario), "--bus", "direct", "--duration", "0.3", "--rerun", "none",
                     "--controllers", "sofntsm", "mobayen", "--out", str(out))
    assert result.returncode == 0, result.stderr
    for name in ("sofntsm", "mobayen"):
        clamped = json.loads((out / name / "metrics.json").read_text())["clamped_commands"]
        assert clamped > 0, "the limit must bite in this test"
        assert f"{name}: torque clamped to the limit in {clamped} of 300 periods" in result.stdout
    assert (out / "table.txt").read_text().count("[2]") == 2  # mark and footnote
    assert "| mobayen [2] |" in metrics_tables(read_runs(out))  # the tables of the folder's report.md


def test_compare_notes_a_run_that_stopped_before_its_first_period(tmp_path, capsys, monkeypatch):
    from sofntsm.cli import main
    from tests.run.test_safety import nan_torque

    nan_torque(monkeypatch)  # computed_torque's first torque is NaN
    code = main(["compare", str(PAPER), "--bus", "direct", "--duration", "0.05", "--rerun", "none",
                 "--controllers", "sofntsm", "computed_torque", "--out", str(tmp_path / "cmp")])
    assert code == 3
    assert "computed_torque (no row): ended in its safe state (t = 0.000000 s: the controller returned" in (
        capsys.readouterr().out)
