"""Yi & Zhai (2019), Table 4, beside a comparison's own indices: each project value with the paper's
and the relative difference (project − paper) / paper, as plain text (`sofntsm compare --paper`) and
Markdown (the comparison's report).

The paper's values (tf = 5 s): IAE in rad·s, ITAE in rad·s², ISV in N²·m²·s (the paper's table labels
them rad, rad s and (N m)²)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from core.metrics import RunMetrics, isv_caption, marked_names
from sofntsm.table_marks import comparison_marks

# {controller: {index: (joint 1, joint 2)}}, the paper's Table 4
PAPER_TABLE4: dict[str, dict[str, tuple[float, float]]] = {
    "sofntsm": {"iae": (0.1254, 0.0720), "itae": (0.0293, 0.0156), "isv": (705.0, 825.0)},
    "boukattaya": {"iae": (0.2021, 0.1441), "itae": (0.0735, 0.0482), "isv": (682.0, 852.0)},
    "mobayen": {"iae": (0.1394, 0.1119), "itae": (0.0626, 0.0580), "isv": (921.0, 656.0)},
}
PAPER_TF_S = 5.0
INDICES = (("iae", "IAE (rad·s)"), ("itae", "ITAE (rad·s²)"), ("isv", "ISV (N²·m²·s)"))
# The file `sofntsm compare --paper` leaves in the comparison folder; its report then shows the table.
SIDE_BY_SIDE_FILE = "paper_table.txt"
_GAP = "  "


def paper_value(controller: str, index: str, joint: int) -> float | None:
    """Table 4's value (joint from 1), None where the paper has none."""
    values = PAPER_TABLE4.get(controller, {}).get(index)
    return None if values is None or not 1 <= joint <= len(values) else values[joint - 1]


def relative_difference(project: float, paper: float) -> float:
    """(project − paper) / paper."""
    return (project - paper) / paper


def format_relative(difference: float) -> str:
    return f"{100 * difference:+.1f} %"


def _rows(metrics_by_controller: Mapping[str, RunMetrics]) -> list[tuple[str, str, list[tuple[str, str, str]]]]:
    """[(controller, index title, [(project, paper, difference) per joint])], as text."""
    rows = []
    for name, metrics in metrics_by_controller.items():
        for index, title in INDICES:
            cells = []
            for j, joint in enumerate(metrics.joints, start=1):
                project, paper = getattr(joint, index), paper_value(name, index, j)
                cells.append((f"{project:.5g}", "—" if paper is None else f"{paper:g}",
                              "—" if paper is None else format_relative(relative_difference(project, paper))))
            rows.append((name, title, cells))
    return rows


def _n_joints(metrics_by_controller: Mapping[str, RunMetrics]) -> int:
    n_joints = {metrics.n_joints for metrics in metrics_by_controller.values()}
    if len(n_joints) != 1:
        raise ValueError(f"need controllers with one common number of joints, got {sorted(n_joints)}")
    return n_joints.pop()


def format_side_by_side(metrics_by_controller: Mapping[str, RunMetrics], marks: Mapping[str, str] | None = None,
                        duration_s: float | None = None) -> str:
    """Plain text: one line per controller and index, per joint the project's value, the paper's and the
    relative difference; marks (see core.metrics.marked_names) as footnotes."""
    n = _n_joints(metrics_by_controller)
    shown, notes = marked_names(metrics_by_controller, marks)
    header = ["Controllers", "Index"] + [f"J{j} {column}" for j in range(1, n + 1)
                                         for column in ("project", "paper", "diff")]
    body = [[shown[name], title, *(text for cell in cells for text in cell)]
            for name, title, cells in _rows(metrics_by_controller)]
    widths = [max(len(row[k]) for row in [header, *body]) for k in range(len(header))]
    # controller and index left-aligned, the numbers right-aligned
    lines = [_GAP.join(text.ljust(w) if k < 2 else text.rjust(w) for k, (text, w) in enumerate(zip(row, widths)))
             .rstrip() for row in [header, *body]]
    return "\n".join([_title(duration_s), *lines, isv_caption(metrics_by_controller), *notes])


def format_side_by_side_markdown(metrics_by_controller: Mapping[str, RunMetrics],
                                 marks: Mapping[str, str] | None = None, duration_s: float | None = None) -> str:
    """The same as a Markdown (GFM) table, notes below it."""
    n = _n_joints(metrics_by_controller)
    shown, notes = marked_names(metrics_by_controller, marks)

    def row(cells: list[str]) -> str:
        return "| " + " | ".join(cell.replace("|", "\\|") for cell in cells) + " |"

    lines = [_title(duration_s), "",
             row(["Controllers", "Index"] + [f"Joint {j} {column}" for j in range(1, n + 1)
                                             for column in ("project", "paper", "difference")]),
             row(["---", "---"] + ["---:"] * (3 * n))]
    lines += [row([shown[name], title, *(text for cell in cells for text in cell)])
              for name, title, cells in _rows(metrics_by_controller)]
    notes = [isv_caption(metrics_by_controller), *notes]
    return "\n".join(lines + [""] + [note + "  " for note in notes])


def _title(duration_s: float | None) -> str:
    title = f"Yi & Zhai (2019) Table 4 (tf = {PAPER_TF_S:g} s) beside this comparison"
    if duration_s is not None and abs(duration_s - PAPER_TF_S) > 1e-9:
        title += f" (tf = {duration_s:g} s here: not like for like)"
    return title + "; difference = (project − paper) / paper"


def write_side_by_side(folder: Path, metrics_by_controller: Mapping[str, RunMetrics],
                       marks: Mapping[str, str] | None = None, duration_s: float | None = None,
                       wanted: bool = True) -> str | None:
    """The plain-text table, also written to folder/SIDE_BY_SIDE_FILE (which the report looks for).
    wanted False: no table, and the file of an earlier comparison into the same folder is removed."""
    path = Path(folder) / SIDE_BY_SIDE_FILE
    if not wanted or not metrics_by_controller:
        path.unlink(missing_ok=True)
        return None
    text = format_side_by_side(metrics_by_controller, marks, duration_s)
    path.write_text(text + "\n")
    return text


def report_lines(folder: Path, runs) -> list[str]:
    """Markdown lines for the report of a comparison folder compared with --paper (it holds
    SIDE_BY_SIDE_FILE); [] otherwise. runs: sofntsm.report.RunData of the folder."""
    if not (Path(folder) / SIDE_BY_SIDE_FILE).is_file():
        return []
    measured = {run.controller: run.metrics for run in runs if run.metrics is not None}
    if not measured:
        return []
    durations = {run.summary.get("duration_s") for run in runs}
    duration_s = durations.pop() if len(durations) == 1 else None
    marks = comparison_marks({run.controller: run.summary for run in runs})
    return ["## The paper's Table 4 beside these runs", "",
            format_side_by_side_markdown(measured, marks, duration_s), ""]
