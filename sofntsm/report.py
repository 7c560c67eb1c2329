"""A static report of a run folder, for papers and pull requests: PNG figures of the same panels as the
Rerun blueprint (the paper's Figs 3-8, or Figs 12-14 for a comparison) and the metrics as Markdown
tables in Table 4's layout.

A run folder holds trace.npz (every signal with its shape, core.trace.Trace.write_npz; folders
written before it have only trace.csv, flat columns as core.trace.Trace.columns names them: t, q1,
q2, q_desired1, ..., m2) and metrics.json ({"controller", "scenario", "events": [{"t_s", "text"}],
"metrics": RunMetrics.to_dict() or null, ...}, as sofntsm.run.run_summary writes it). A comparison
folder holds one such folder per controller. matplotlib is the optional extra "report", imported on
use; figures are drawn on Agg canvases, so no display is needed."""

from __future__ import annotations

import csv
import json
import math
import re
import zipfile
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from core.events import Event
from core.metrics import APPLIED, COMMANDED, JointMetrics, RunMetrics, format_markdown_table
from sofntsm import paper_table
from sofntsm.figures import (COMPARISON_FIGURES, GHOST_COLOR, PAPER_FIGURES, UNITS, Figure, component_labels,
                             controller_color, event_rows, figure_panels, series_colors, series_name,
                             unplaced_signals)
from sofntsm.table_marks import comparison_marks

SUMMARY_FILE = "metrics.json"
TRACE_FILES = ("trace.npz", "trace.csv")  # the first there is read
FURTHER_INDICES = (("peak_torque_nm", "peak |τ| (N m)"), ("final_error_rad", "|e(t_f)| (rad)"),
                   ("chattering_nm_per_s", "Σ|Δτ|/T (N m/s)"))
# The README's picture: these figures' panels, one row each, joints side by side; then the adaptive gains.
OVERVIEW_ROWS = ("fig03_positions", "fig05_position_errors", "fig06_torques", "fig07_sliding_surfaces")
PAPER_ORDER = ("sofntsm", "boukattaya", "mobayen")  # a comparison's controllers in the paper's order, then the rest
DPI = 110
_COMPONENT = re.compile(r"^(.*\D)(\d+)$")


@dataclass(frozen=True)
class RunData:
    controller: str
    scenario: str
    signals: dict[str, np.ndarray]  # by trace signal name: (n_steps,) or (n_steps, n)
    metrics: RunMetrics | None
    events: list[Event]
    summary: dict  # metrics.json as written


# ---- reading ---------------------------------------------------------------------------------

class RunFolderError(ValueError):
    """A run folder the report cannot read: the file and the problem, on one line."""

    def __init__(self, path: Path, problem: str):
        super().__init__(f"{path}: {problem}")


def is_run_dir(folder: Path) -> bool:
    folder = Path(folder)
    return (folder / SUMMARY_FILE).is_file() and any((folder / name).is_file() for name in TRACE_FILES)


def read_trace(run_dir: Path) -> dict[str, np.ndarray]:
    """A run folder's signals by name: from trace.npz, or from trace.csv in an older folder; a
    trace that is unreadable, has no periods, no time "t" or signals of unequal length is a RunFolderError."""
    npz = Path(run_dir) / TRACE_FILES[0]
    if not npz.is_file():
        return read_trace_csv(Path(run_dir) / TRACE_FILES[1])
    unreadable = (OSError, EOFError, ValueError, zipfile.BadZipFile, zlib.error)  # truncated, empty, pickled objects
    try:
        stored = np.load(npz)
    except unreadable as error:
        raise RunFolderError(npz, f"not a readable trace ({type(error).__name__}: {error})") from None
    if not isinstance(stored, np.lib.npyio.NpzFile):  # a plain array: a .npy file under this name
        raise RunFolderError(npz, "not a trace of named signals")
    try:
        with stored:
            signals = {name: stored[name] for name in stored.files}
    except unreadable as error:
        raise RunFolderError(npz, f"not a readable trace ({type(error).__name__}: {error})") from None
    for name, values in signals.items():
        if values.dtype.kind not in "fiub":
            raise RunFolderError(npz, f"signal {name!r} is not numeric (dtype {values.dtype})")
    return _checked_trace(npz, signals)


def _checked_trace(path: Path, signals: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    if "t" not in signals:
        raise RunFolderError(path, "no time signal 't'")
    n = len(signals["t"])
    if n == 0:
        raise RunFolderError(path, "no periods (an empty trace)")
    for name, values in signals.items():
        if values.ndim not in (1, 2) or len(values) != n:
            raise RunFolderError(path, f"signal {name!r} has shape {values.shape}, not {n} rows as 't' has")
    return {name: values.astype(float, copy=False) for name, values in signals.items()}


def read_trace_csv(path: Path) -> dict[str, np.ndarray]:
    """Signals from trace.csv's flat columns: q1, ..., qn back into "q" of shape (n_steps, n); a column
    whose trailing number does not start a run 1, 2, ... (such as "m2") is a scalar signal."""
    try:
        with open(path, newline="") as file:
            reader = csv.reader(file)
            header = next(reader, [])
            if not header:
                raise RunFolderError(path, "empty (no header line)")
            rows = []
            for row in reader:
                if len(row) != len(header):
                    raise RunFolderError(path, f"line {reader.line_num}: {len(row)} cells, the header has "
                                               f"{len(header)} (a truncated file?)")
                try:
                    rows.append([float(cell) for cell in row])
                except ValueError:
                    column, cell = next((h, c) for h, c in zip(header, row) if not _is_number(c))
                    raise RunFolderError(path, f"line {reader.line_num}, column {column!r}: {cell!r} is not "
                                               "a number") from None
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        raise RunFolderError(path, f"not a readable trace ({error})") from None
    data = np.array(rows, dtype=float).reshape(len(rows), len(header))
    signals: dict[str, np.ndarray] = {}
    k = 0
    while k < len(header):
        match = _COMPONENT.match(header[k])
        if match and match.group(2) == "1":
            base, width = match.group(1), 1
            while k + width < len(header) and header[k + width] == f"{base}{width + 1}":
                width += 1
            signals[base] = data[:, k:k + width]
            k += width
        else:
            signals[header[k]] = data[:, k]
            k += 1
    return _checked_trace(path, signals)


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def _metrics_from_dict(table: Mapping[str, Mapping[str, float | None]] | None,
                       isv_signal: str | None = None) -> RunMetrics | None:
    """RunMetrics.to_dict() read back; a null value (non-finite in the run) becomes NaN. isv_signal:
    metrics.json's, none in a folder written before ISV could be of the applied torque (then tau)."""
    if not table:
        return None
    n = len(next(iter(table.values())))
    joints = []
    for j in range(1, n + 1):
        values = {}
        for field in fields(JointMetrics):
            if field.name in table:
                value = table[field.name].get(f"joint{j}")
                values[field.name] = math.nan if value is None else float(value)
        joints.append(JointMetrics(**values))
    return RunMetrics(tuple(joints), isv_signal or COMMANDED)


def read_summary(path: Path) -> dict:
    """metrics.json as sofntsm.run.run_summary writes it; anything else is a RunFolderError."""
    try:
        text = path.read_text()
        summary = json.loads(text)
    except (OSError, UnicodeDecodeError) as error:
        raise RunFolderError(path, f"not readable ({error})") from None
    except json.JSONDecodeError as error:
        raise RunFolderError(path, "empty" if not text.strip() else f"not JSON ({error})") from None
    if not isinstance(summary, dict):
        raise RunFolderError(path, f"not a JSON object but a {type(summary).__name__}")
    for key, kinds in (("controller", str), ("scenario", str), ("safe_stop", (str, type(None))),
                       ("duration_s", (int, float, type(None))), ("period_s", (int, float, type(None))),
                       ("clamped_commands", (int, type(None))), ("events", list), ("metrics", (dict, type(None)))):
        value = summary.get(key)
        if key in summary and (not isinstance(value, kinds) or isinstance(value, bool)):
            raise RunFolderError(path, f"{key}: {value!r} is not what sofntsm writes there")
    controller = summary.get("controller", "unnamed")
    if controller in ("", ".", "..") or any(sep in controller for sep in "/\\"):  # a comparison's figures go there
        raise RunFolderError(path, f"controller: {controller!r} is no controller name")
    for k, event in enumerate(summary.get("events", [])):
        if not (isinstance(event, dict) and isinstance(event.get("t_s"), (int, float))
                and isinstance(event.get("text"), str)):
            raise RunFolderError(path, f"events[{k}]: not an event {{\"t_s\": s, \"text\": ...}}")
    if summary.get("isv_signal") not in (None, COMMANDED, APPLIED):
        raise RunFolderError(path, f"isv_signal: {summary['isv_signal']!r} is not what sofntsm writes there")
    metrics = summary.get("metrics") or {}
    for index, joints in metrics.items():
        if not (isinstance(joints, dict) and joints
                and all(value is None or isinstance(value, (int, float)) for value in joints.values())):
            raise RunFolderError(path, f"metrics.{index}: not a number (or null) per joint")
    if len({len(joints) for joints in metrics.values()}) > 1:
        raise RunFolderError(path, "metrics: not the same joints for every index")
    return summary


def read_run(run_dir: Path) -> RunData:
    run_dir = Path(run_dir)
    if not any((run_dir / name).is_file() for name in TRACE_FILES):
        raise RunFolderError(run_dir, f"{SUMMARY_FILE} but no trace ({' or '.join(TRACE_FILES)})")
    summary = read_summary(run_dir / SUMMARY_FILE)
    return RunData(controller=summary.get("controller", run_dir.name), scenario=summary.get("scenario", ""),
                   signals=read_trace(run_dir), metrics=_metrics_from_dict(summary.get("metrics"), summary.get("isv_signal")),
                   events=[Event(float(e["t_s"]), e["text"], e.get("severity", "info")) for e in summary.get("events", [])], summary=summary)


def read_runs(folder: Path) -> list[RunData]:
    """The run of a run folder, or the runs of a comparison folder's subfolders (PAPER_ORDER, then by name)."""
    folder = Path(folder)
    if (folder / SUMMARY_FILE).is_file():
        return [read_run(folder)]
    runs = [read_run(sub) for sub in sorted(folder.iterdir()) if sub.is_dir() and (sub / SUMMARY_FILE).is_file()]
    if not runs:
        raise FileNotFoundError(f"{folder}: neither a run folder ({SUMMARY_FILE} and {' or '.join(TRACE_FILES)}) "
                                "nor one of run folders")
    rank = {name: k for k, name in enumerate(PAPER_ORDER)}
    return sorted(runs, key=lambda run: (rank.get(run.controller, len(rank)), run.controller))


# ---- figures ---------------------------------------------------------------------------------

def _new_figure(width_in: float, height_in: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure as MplFigure

    figure = MplFigure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def _rgb(color: Sequence[int]) -> tuple[float, ...]:
    return tuple(c / 255 for c in color[:3])


def _mark_events(axes, events: Sequence[tuple[float, str, str]]) -> None:
    for t, _, _ in events:
        axes.axvline(t, color="0.6", linestyle=":", linewidth=1)


def _draw_panel(axes, t, members, signals, colors, ghosts, unit, events, label_prefix: str = "") -> None:
    for name, label in members:
        values = signals[name]
        column = values if values.ndim == 1 else values[:, component_labels(name, values).index(label)]
        ghost = name in ghosts
        axes.plot(t, column, color=_rgb(colors.get((name, label), GHOST_COLOR)), linewidth=1.0 if ghost else 1.3,
                  linestyle="--" if ghost else "-", label=label_prefix + series_name(name, label))
    _mark_events(axes, events)
    axes.set_ylabel(unit)
    axes.grid(True, alpha=0.3)
    axes.legend(loc="upper right", fontsize="small")  # "best" scans every point: seconds per figure


def _save(figure, path: Path) -> Path:
    figure.savefig(path, dpi=DPI)
    return path


def plot_figure(figure: Figure, run: RunData, out_dir: Path) -> Path | None:
    """One of the paper's figures as a PNG, one panel per joint stacked; None when the run lacks its signals."""
    panels = figure_panels(figure, run.signals)
    if not panels:
        return None
    colors, events = series_colors(run.signals), event_rows(run.events)
    page = _new_figure(7.0, 0.6 + 2.3 * len(panels))
    axes_list = page.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
    for axes, (title, members) in zip(axes_list, panels):
        _draw_panel(axes, run.signals["t"], members, run.signals, colors, figure.ghosts, figure.unit, events)
        axes.set_title(title, fontsize="medium")
    axes_list[-1].set_xlabel("t (s)")
    page.suptitle(f"{figure.title}: {run.scenario}, {run.controller}")
    return _save(page, out_dir / f"{figure.key}.png")


def plot_other_signals(run: RunData, out_dir: Path) -> Path | None:
    """Signals no figure shows (controller internals), one panel each with all components."""
    names = unplaced_signals(run.signals)
    if not names:
        return None
    colors, events = series_colors(run.signals), event_rows(run.events)
    rows = -(-len(names) // 2)
    page = _new_figure(10.0, 0.6 + 2.3 * rows)
    axes_grid = page.subplots(rows, 2, sharex=True, squeeze=False)
    for k, axes in enumerate(axes_grid.flat):
        if k >= len(names):
            axes.set_visible(False)
            continue
        name = names[k]
        members = [(name, label) for label in component_labels(name, run.signals[name])]
        _draw_panel(axes, run.signals["t"], members, run.signals, colors, (), UNITS.get(name, ""), events)
        axes.set_title(name, fontsize="medium")
        if k >= len(names) - 2:
            axes.set_xlabel("t (s)")
    page.suptitle(f"Other signals: {run.scenario}, {run.controller}")
    return _save(page, out_dir / "other_signals.png")


def plot_overview(run: RunData, out_path: Path) -> Path | None:
    """One picture of a run: positions, errors, torques and sliding surfaces per joint, then the adaptive
    parameters (the README's figure)."""
    by_key = {figure.key: figure for figure in PAPER_FIGURES}
    rows = [(by_key[key], figure_panels(by_key[key], run.signals)) for key in OVERVIEW_ROWS]
    rows = [(figure, panels) for figure, panels in rows if panels]
    adaptive = figure_panels(by_key["fig08_adaptive"], run.signals)
    if not rows:
        return None
    n_cols = max(len(panels) for _, panels in rows)
    n_rows = len(rows) + bool(adaptive)
    page = _new_figure(min(5.0 * n_cols, 20.0), 0.6 + 2.2 * n_rows)  # six joints still fit a page
    grid = page.add_gridspec(n_rows, n_cols)
    colors, events = series_colors(run.signals), event_rows(run.events)
    t = run.signals["t"]
    for r, (figure, panels) in enumerate(rows):
        for c, (title, members) in enumerate(panels):
            axes = page.add_subplot(grid[r, c])
            _draw_panel(axes, t, members, run.signals, colors, figure.ghosts, figure.unit, events)
            axes.set_title(title, fontsize="medium")
    if adaptive:
        figure = by_key["fig08_adaptive"]
        axes = page.add_subplot(grid[-1, :])
        _draw_panel(axes, t, adaptive[0][1], run.signals, colors, figure.ghosts, figure.unit, events)
        axes.set_title(adaptive[0][0], fontsize="medium")
        axes.set_xlabel("t (s)")
    page.suptitle(f"{run.scenario}: {run.controller}")
    return _save(page, out_path)


def plot_comparison_figure(figure: Figure, runs: Sequence[RunData], out_dir: Path) -> Path | None:
    """Figs 12-14: every controller's signal in each joint's panel, the first run's reference dashed."""
    first = runs[0]
    panels = figure_panels(figure, first.signals)
    if not panels:
        return None
    page = _new_figure(7.0, 0.6 + 2.3 * len(panels))
    axes_list = page.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
    for axes, (title, members) in zip(axes_list, panels):
        label = members[0][1]
        ghosts = [(ghost, label) for ghost in figure.ghosts if ghost in first.signals]
        if ghosts:
            _draw_panel(axes, first.signals["t"], ghosts, first.signals, {}, figure.ghosts, figure.unit, [])
        for k, run in enumerate(runs):
            present = [(name, label) for name in figure.signals if name in run.signals and name not in figure.ghosts]
            colors = {member: controller_color(run.controller, k) for member in present}
            _draw_panel(axes, run.signals["t"], present, run.signals, colors, (), figure.unit,
                        event_rows(run.events) if k == 0 else [], label_prefix=f"{run.controller}: ")
        axes.set_title(title, fontsize="medium")
    axes_list[-1].set_xlabel("t (s)")
    page.suptitle(f"{figure.title}: {first.scenario}, {len(runs)} controllers")
    return _save(page, out_dir / f"{figure.key}.png")


def write_run_figures(run: RunData, out_dir: Path) -> list[tuple[str, Path]]:
    """All figures of one run: [(title, PNG path), ...]."""
    out_dir.mkdir(parents=True, exist_ok=True)
    written = [("Overview", plot_overview(run, out_dir / "overview.png"))]
    written += [(figure.title, plot_figure(figure, run, out_dir)) for figure in PAPER_FIGURES]
    written.append(("Other signals", plot_other_signals(run, out_dir)))
    return [(title, path) for title, path in written if path is not None]


# ---- Markdown --------------------------------------------------------------------------------

def metrics_tables(runs: Sequence[RunData]) -> str:
    """Table 4 (IAE, ITAE, ISV per joint) and the further indices, for the runs that have metrics."""
    measured = {run.controller: run.metrics for run in runs if run.metrics is not None}
    if not measured:
        return "No metrics: the run stopped before two control periods.\n"
    marks = comparison_marks({run.controller: run.summary for run in runs})
    return ("## Performance indices (Table 4 layout)\n\n" + format_markdown_table(measured, marks=marks) + "\n\n"
            "## Further indices\n\n" + format_markdown_table(measured, FURTHER_INDICES, marks) + "\n")


def _run_lines(run: RunData) -> list[str]:
    summary = run.summary
    lines = []
    if summary.get("duration_s") is not None and summary.get("period_s"):
        lines.append(f"{summary['duration_s']:g} s simulated at a {1e3 * summary['period_s']:g} ms control period.")
    if summary.get("safe_stop"):
        lines.append(f"**Safe stop:** {summary['safe_stop']}")
    rows = event_rows(run.events)
    if rows:
        lines += ["", "Events:", ""] + [f"- t = {t:.3f} s: {text}" for t, text, _ in rows]
    return lines


def _images(figures: Sequence[tuple[str, Path]], relative_to: Path) -> list[str]:
    return [line for title, path in figures
            for line in (f"#### {title}", "", f"![{title}]({path.relative_to(relative_to).as_posix()})", "")]


def write_report(run_dir: Path, out_dir: Path | None = None) -> Path:
    """PNG figures and report.md for a run folder or a comparison folder, into out_dir (default
    RUN_DIR/report). Returns the path of report.md."""
    run_dir = Path(run_dir)
    out_dir = Path(out_dir) if out_dir is not None else run_dir / "report"
    runs = read_runs(run_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    scenario = runs[0].scenario
    if len(runs) == 1 and is_run_dir(run_dir):
        run = runs[0]
        lines = [f"# Run report: {scenario}, {run.controller}", "", *_run_lines(run), "", metrics_tables(runs),
                 "## Figures", "", *_images(write_run_figures(run, out_dir), out_dir)]
    else:
        comparison = [(figure.title, plot_comparison_figure(figure, runs, out_dir)) for figure in COMPARISON_FIGURES]
        controllers = ", ".join(f"`{run.controller}`" for run in runs)
        lines = [f"# Comparison report: {scenario}", "", f"Controllers: {controllers}",
                 "", metrics_tables(runs), *paper_table.report_lines(run_dir, runs), "## Figs 12-14", "",
                 *_images([(title, path) for title, path in comparison if path is not None], out_dir)]
        for run in runs:
            figures = write_run_figures(run, out_dir / run.controller)
            lines += [f"## {run.controller}", "", *_run_lines(run), "", *_images(figures, out_dir)]
    report = out_dir / "report.md"
    report.write_text("\n".join(lines).rstrip() + "\n")
    return report
