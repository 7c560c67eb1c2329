"""summary.md of a study: per controller the number of runs, the failures (safe stops and errors) and
their rate, and for IAE, ITAE and ISV (those kept) per joint the mean over the runs that finished
with a 95 % confidence interval of that mean (Student's t, the runs taken as independent draws)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pyarrow as pa

from sofntsm.study.study_file import Study
from sofntsm.study.table import failed

SUMMARY = "summary.md"
SUMMARIZED = (("iae", "IAE (rad s)"), ("itae", "ITAE (rad s^2)"), ("isv", "ISV (N^2 m^2 s)"))
CONFIDENCE = 0.95


def mean_interval(values: np.ndarray) -> tuple[float, float, float] | None:
    """(mean, low, high) of the finite values, the interval Student's t at CONFIDENCE; None if none."""
    values = values[np.isfinite(values)]
    if values.size == 0:
        return None
    mean = float(np.mean(values))
    if values.size < 2:
        return mean, math.nan, math.nan
    from scipy.stats import t

    half = float(t.ppf(0.5 + CONFIDENCE / 2, values.size - 1) * np.std(values, ddof=1) / math.sqrt(values.size))
    return mean, mean - half, mean + half


def _cell(stats: tuple[float, float, float] | None) -> str:
    if stats is None:
        return "—"
    mean, low, high = stats
    return f"{mean:.4g}" if math.isnan(low) else f"{mean:.4g} [{low:.4g}, {high:.4g}]"


def summary_markdown(study: Study, table: pa.Table, controllers: tuple[str, ...], n_joints: int) -> str:
    kept = [(name, label) for name, label in SUMMARIZED if name in study.metrics]
    rows_failed = np.array(failed(table), dtype=bool)
    names = np.array(table.column("controller").to_pylist(), dtype=object)
    header = ["controller", "runs", "failed", "failure rate"]
    header += [f"{label} joint {j}" for _, label in kept for j in range(1, n_joints + 1)]
    lines = [f"# Study {study.name}", "",
             f"{table.num_rows} runs; means over the runs that finished, [95 % confidence interval of the mean].", "",
             "| " + " | ".join(header) + " |", "|" + "---|" * 1 + "---:|" * (len(header) - 1)]
    for controller in controllers:
        mine = names == controller
        runs, failures = int(mine.sum()), int((mine & rows_failed).sum())
        cells = [controller, str(runs), str(failures), f"{failures / runs:.1%}" if runs else "—"]
        finished = mine & ~rows_failed
        for name, _ in kept:
            for j in range(1, n_joints + 1):
                column = np.array(table.column(f"{name}_joint{j}").to_pylist(), dtype=float)
                cells.append(_cell(mean_interval(column[finished])))
        lines.append("| " + " | ".join(cells) + " |")
    reasons = sorted({text for text in table.column("safe_stop").to_pylist() + table.column("error").to_pylist() if text})
    if reasons:
        lines += ["", "Failures:", ""] + [f"- {text}" for text in reasons[:20]]
        if len(reasons) > 20:
            lines.append(f"- ... and {len(reasons) - 20} more (see results.parquet)")
    return "\n".join(lines) + "\n"


def write_summary(study: Study, table: pa.Table, controllers: tuple[str, ...], n_joints: int, out_dir: Path,
                  traces: list = ()) -> Path:
    """summary.md; traces: the study.traces.KeptTrace of --keep-traces, listed after the table."""
    text = summary_markdown(study, table, controllers, n_joints)
    if traces:
        from sofntsm.study.traces import traces_markdown

        text += traces_markdown(list(traces), Path(out_dir))
    target = Path(out_dir) / SUMMARY
    target.write_text(text)
    return target
