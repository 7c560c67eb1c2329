"""The static report of a run folder: the trace read back from trace.npz (trace.csv in older folders),
PNG figures that show data, and the metrics of metrics.json in Table 4's Markdown layout."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from core.metrics import JointMetrics, RunMetrics, format_markdown_table
from sofntsm.report import read_run, read_trace, read_trace_csv, write_report
from core.trace import Trace

DT = 1e-3  # s
N = 400
METRIC_NAMES = ("iae", "itae", "isv", "peak_torque_nm", "final_error_rad", "chattering_nm_per_s")


def synthetic_trace(seed: int, n: int = N, joints: int = 2, load: str = "m2_actual") -> Trace:
    """Smooth random curves shaped like a run's signals (per-period records, as the loop makes them)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * DT
    phase = rng.uniform(0, 2 * np.pi, size=(12, max(joints, 3)))
    wave = lambda i, width=joints: np.sin(2 * np.pi * 3 * t[:, None] + phase[i, :width]) * rng.uniform(0.5, 2)  # noqa: E731
    trace = Trace(n)
    columns = {"q": wave(0), "q_desired": wave(1), "q_true": wave(2), "qdot": wave(3), "qdot_desired": wave(4),
               "e": wave(5), "edot": wave(6), "tau": 30 * wave(7), "s": wave(8), "sigma": wave(9),
               "v_hat": np.abs(wave(10, 3)), "tau_d": wave(11), "gamma_hat": wave(0, 1)}
    for k in range(n):
        trace.record(k, {"t": t[k], **{name: values[k] for name, values in columns.items()},
                         load: 1.5 if k < n // 2 else 2.0})
    return trace


def metrics_table(rng: np.random.Generator) -> dict:
    """RunMetrics.to_dict()'s layout with arbitrary values, 5 significant digits so they print as written."""
    return {name: {f"joint{j}": float(f"{rng.uniform(0.01, 900):.5g}") for j in (1, 2)} for name in METRIC_NAMES}


def make_run_dir(folder: Path, controller: str, seed: int, metrics: dict | None,
                 older: bool = False, joints: int = 2) -> tuple[Trace, dict | None]:
    """A run folder as sofntsm.run.write_run_dir writes it; older: as it wrote it before trace.npz and
    m2_actual (trace.csv only, the load mass named m2)."""
    folder.mkdir(parents=True)
    trace = synthetic_trace(seed, joints=joints, load="m2" if older else "m2_actual")
    trace.write_csv(folder / "trace.csv")
    if not older:
        trace.write_npz(folder / "trace.npz")
    summary = {"scenario": "synthetic", "scenario_file": "synthetic.toml", "controller": controller,
               "period_s": DT, "duration_s": N * DT, "safe_stop": None, "clamped_commands": 0,
               "events": [{"t_s": 0.2, "text": "load change: m2 1.5 kg -> 2 kg", "severity": "info"}], "wall_time_s": 0.1,
               "metrics": metrics}
    (folder / "metrics.json").write_text(json.dumps(summary))
    return trace, metrics


def table_row(markdown: str, controller: str, section: str) -> list[str]:
    """Cells of the controller's row in the table under the heading that contains section."""
    part = markdown.split(section, 1)[1].split("\n#", 1)[0]
    for line in part.splitlines():
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
        if cells[0] == controller:
            return cells[1:]
    raise AssertionError(f"no row for {controller} under {section}")


def assert_shows_data(path: Path, color: tuple[int, int, int] | None = None) -> None:
    """A real picture: a sensible size, not one flat colour, and (if given) lines of that colour drawn."""
    image = np.asarray(Image.open(path).convert("RGB")).astype(int)
    height, width, _ = image.shape
    assert width >= 400 and height >= 300, (width, height)
    assert image.std() > 10
    if color is not None:
        close = np.abs(image - np.array(color)).sum(axis=2) < 40
        assert close.sum() > 300, f"{path.name}: hardly any pixels of {color}"


def test_trace_csv_reads_back_into_the_traces_signals(tmp_path):
    trace = synthetic_trace(seed=1, load="m2")
    trace.write_csv(tmp_path / "trace.csv")
    signals = read_trace_csv(tmp_path / "trace.csv")
    assert set(signals) == set(trace.names())
    for name in trace.names():
        np.testing.assert_array_equal(signals[name].reshape(trace[name].shape), trace[name], err_msg=name)
    assert signals["q"].shape == (N, 2) and signals["v_hat"].shape == (N, 3)
    assert signals["m2"].shape == (N,)  # a scalar signal, not component 2 of "m"


def test_trace_npz_keeps_every_signals_shape(tmp_path):
    trace = Trace(5)
    rng = np.random.default_rng(8)
    for k in range(5):  # a one-joint signal and a scalar whose name ends in a digit: what CSV cannot tell apart
        trace.record(k, {"t": k * DT, "q": rng.normal(size=6), "w": rng.normal(size=1), "x2": rng.normal()})
    trace.write_npz(tmp_path / "trace.npz")
    signals = read_trace(tmp_path)
    assert set(signals) == {"t", "q", "w", "x2"}
    for name in trace.names():
        assert signals[name].shape == trace[name].shape, name
        np.testing.assert_array_equal(signals[name], trace[name])


def test_an_older_run_folder_is_read_from_its_csv_with_m2(tmp_path):
    trace, _ = make_run_dir(tmp_path / "run", "sofntsm", seed=9, metrics=None, older=True)
    assert not (tmp_path / "run" / "trace.npz").exists()
    np.testing.assert_array_equal(read_run(tmp_path / "run").signals["q"], trace["q"])
    report = write_report(tmp_path / "run")
    assert_shows_data(report.parent / "load.png")


def test_six_joints_get_six_panels_per_figure(tmp_path):
    make_run_dir(tmp_path / "two", "sofntsm", seed=10, metrics=None)
    trace, _ = make_run_dir(tmp_path / "six", "sofntsm", seed=10, metrics=None, joints=6)
    assert read_run(tmp_path / "six").signals["tau"].shape == (N, 6)
    heights = {}
    for name in ("two", "six"):
        report = write_report(tmp_path / name)
        heights[name] = Image.open(report.parent / "fig06_torques.png").height
        assert_shows_data(report.parent / "fig06_torques.png")
    # One panel per joint stacked, 2.3 in each beside a 0.6 in title.
    assert heights["six"] / heights["two"] == pytest.approx((0.6 + 6 * 2.3) / (0.6 + 2 * 2.3), rel=0.02)


def test_run_report_has_the_papers_figures_and_the_metrics(tmp_path):
    rng = np.random.default_rng(2)
    _, metrics = make_run_dir(tmp_path / "run", "sofntsm", seed=3, metrics=metrics_table(rng))
    report = write_report(tmp_path / "run")
    assert report == tmp_path / "run" / "report" / "report.md"
    markdown = report.read_text()

    table4 = table_row(markdown, "sofntsm", "Table 4")
    assert table4 == [f"{metrics[name][f'joint{j}']:.5g}" for name in ("iae", "itae", "isv") for j in (1, 2)]
    further = table_row(markdown, "sofntsm", "Further indices")
    assert further == [f"{metrics[name][f'joint{j}']:.5g}" for name in METRIC_NAMES[3:] for j in (1, 2)]
    assert "t = 0.200 s: load change" in markdown

    for name in ("overview", "fig03_positions", "fig04_velocities", "fig05_position_errors", "fig06_torques",
                 "fig07_sliding_surfaces", "fig07_sigma", "fig08_adaptive", "disturbance", "load"):
        png = report.parent / f"{name}.png"
        assert png.is_file(), name
        assert f"]({name}.png)" in markdown
        assert_shows_data(png)
    assert not (report.parent / "acceleration.png").exists()  # the trace has no acceleration signals
    # The true position (drawn over the measured one) in the second series colour, matplotlib's orange.
    assert_shows_data(report.parent / "fig03_positions.png", color=(255, 127, 14))


def test_comparison_report_tabulates_every_controller(tmp_path):
    rng = np.random.default_rng(4)
    expected = {}
    for seed, name in enumerate(("mobayen", "boukattaya", "sofntsm")):
        _, expected[name] = make_run_dir(tmp_path / "compare" / name, name, seed=10 + seed, metrics=metrics_table(rng))
    report = write_report(tmp_path / "compare", tmp_path / "out")
    markdown = report.read_text()
    for name, metrics in expected.items():
        assert table_row(markdown, name, "Table 4") == [
            f"{metrics[index][f'joint{j}']:.5g}" for index in ("iae", "itae", "isv") for j in (1, 2)]
    rows = [line.split("|")[1].strip() for line in markdown.split("Table 4", 1)[1].split("\n#", 1)[0].splitlines()
            if line.startswith("| ") and line.split("|")[1].strip() in expected]
    assert rows == ["sofntsm", "boukattaya", "mobayen"]  # the paper's order
    for figure in ("fig12_positions", "fig13_errors", "fig14_torques"):
        assert_shows_data(tmp_path / "out" / f"{figure}.png")
    for name in expected:
        assert_shows_data(tmp_path / "out" / name / "fig06_torques.png")
        assert f"]({name}/fig06_torques.png)" in markdown


def test_a_run_without_metrics_says_so(tmp_path):
    make_run_dir(tmp_path / "run", "sofntsm", seed=5, metrics=None)
    markdown = write_report(tmp_path / "run").read_text()
    assert "No metrics" in markdown
    assert "| sofntsm |" not in markdown


def test_non_finite_metrics_written_as_null_show_as_nan(tmp_path):
    metrics = metrics_table(np.random.default_rng(6))
    metrics["isv"]["joint2"] = None
    make_run_dir(tmp_path / "run", "sofntsm", seed=7, metrics=metrics)
    markdown = write_report(tmp_path / "run").read_text()
    assert table_row(markdown, "sofntsm", "Table 4")[5] == "nan"


def test_a_folder_without_runs_is_refused(tmp_path):
    with pytest.raises(FileNotFoundError):
        write_report(tmp_path)


def test_markdown_table_has_table_4s_layout():
    def run(*values):
        return RunMetrics(tuple(JointMetrics(iae=v, itae=2 * v, isv=3 * v, peak_torque_nm=0, final_error_rad=0,
                                             chattering_nm_per_s=0) for v in values))
    text = format_markdown_table({"sofntsm": run(0.125, 0.5), "mobayen": run(1.5, 7.25)})
    lines = [line for line in text.splitlines() if line.startswith("|")]
    assert text.splitlines()[len(lines):] == ["", "ISV: ∫ τ² dt of the commanded torque (tau)  "]  # below it
    cells = [[cell.strip() for cell in re.split(r"(?<!\\)\|", line)[1:-1]] for line in lines]
    assert len({len(row) for row in cells}) == 1  # GFM: every row as wide as the header
    assert cells[0][0] == "Controllers" and cells[0][1].startswith("IAE") and cells[0][3].startswith("ITAE")
    assert cells[0][5].startswith("ISV") and cells[0][2] == cells[0][4] == ""
    assert set(cells[1]) <= {"---", "---:"}
    assert cells[2] == ["Joints"] + ["Joint 1", "Joint 2"] * 3
    assert cells[3] == ["sofntsm", "0.125", "0.5", "0.25", "1", "0.375", "1.5"]
    assert cells[4] == ["mobayen", "1.5", "7.25", "3", "14.5", "4.5", "21.75"]


def test_markdown_table_escapes_pipes_in_titles():
    metrics = RunMetrics((JointMetrics(1, 1, 1, 2.5, 0, 0),))
    text = format_markdown_table({"sofntsm": metrics}, (("peak_torque_nm", "peak |τ| (N m)"),))
    header = text.splitlines()[0]
    assert re.split(r"(?<!\\)\|", header)[1:-1] == [" Controllers ", " peak \\|τ\\| (N m) "]
