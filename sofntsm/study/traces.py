"""`sweep --keep-traces N`: the Rerun traces of a study's N worst runs, OUT/traces/KEY.rrd (KEY the
table's `key`: the hash of the resolved point and the controller, as in OUT/results/KEY.json).

The study's runs carry no trace through the engines: once the study is done, the N worst runs are
run again on the local pool with their traces on. Every run is a resolved scenario file with its
seeds, so the re-run is the same run; its metrics and safe stop are compared with the study's result
and any difference is reported (in the summary), never hidden.

Worst: the failed runs first (a safe stop or an error, in table order), then the others by the
study's first kept metric summed over the joints, largest first (a non-finite sum first of them)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from sofntsm.study.engines import run_jobs
from sofntsm.study.job import Job
from sofntsm.study.table import failed

TRACES = "traces"


@dataclass(frozen=True)
class KeptTrace:
    key: str
    point: int
    controller: str
    why: str  # what makes it one of the worst: the failure, or the metric's sum
    path: Path | None  # None: the re-run left no trace (it stopped before its first period, or failed to write)
    mismatch: str | None  # None: the re-run gave the study's metrics and safe stop; else what differs


def worst_rows(table: pa.Table, metric: str, n_joints: int, n: int) -> list[int]:
    """The table's row indices of its n worst runs (see the module's docstring)."""
    failures = failed(table)
    sums = np.sum([np.array(table.column(f"{metric}_joint{j}").to_pylist(), dtype=float)
                   for j in range(1, n_joints + 1)], axis=0)

    def rank(row: int) -> tuple:
        return (not failures[row], -sums[row] if math.isfinite(sums[row]) else -math.inf, row)

    return sorted(range(table.num_rows), key=rank)[:n]


def _why(row: dict, metric: str, n_joints: int) -> str:
    if row["safe_stop"] or row["error"]:
        return f"failed: {row['safe_stop'] or row['error']}"
    total = sum(row[f"{metric}_joint{j}"] for j in range(1, n_joints + 1))
    return f"{metric} summed over the joints {total:.5g}"


def _same(first: float, second: float) -> bool:
    return first == second or (math.isnan(first) and math.isnan(second))


def mismatch(study_result: dict, rerun: dict) -> str | None:
    """What differs between a run's result in the study and its re-run; None if nothing."""
    differences = []
    if study_result["safe_stop"] != rerun["safe_stop"]:
        differences.append(f"safe stop {study_result['safe_stop']!r} then {rerun['safe_stop']!r}")
    if study_result["error"] != rerun["error"]:
        differences.append(f"error {study_result['error']!r} then {rerun['error']!r}")
    for name in sorted(study_result["metrics"].keys() | rerun["metrics"].keys()):
        first, second = (result["metrics"].get(name, math.nan) for result in (study_result, rerun))
        if not _same(float(first), float(second)):
            differences.append(f"{name} {first!r} then {second!r}")
    return "; ".join(differences) or None


def keep_traces(table: pa.Table, jobs: dict[str, Job], results: dict[str, dict], metric: str, n_joints: int,
                n: int, out_dir: Path, workers: int = 1) -> list[KeptTrace]:
    """The n worst runs of the table run again on the local pool with their traces into OUT/traces/
    (whose earlier .rrd files are removed first), in worst-first order."""
    folder = Path(out_dir) / TRACES
    folder.mkdir(parents=True, exist_ok=True)
    for earlier in folder.glob("*.rrd"):
        earlier.unlink()
    rows = [table.slice(i, 1).to_pylist()[0] for i in worst_rows(table, metric, n_joints, n)]
    traced = [Job(row["key"], jobs[row["key"]].scenario_file, row["controller"], jobs[row["key"]].metrics,
                  trace_file=str(folder / f"{row['key']}.rrd")) for row in rows]
    reruns = dict(run_jobs(traced, "local", workers))
    kept = []
    for i, row in enumerate(rows):
        rerun = reruns[i]
        written = rerun.get("trace_file")
        differs = mismatch(results[row["key"]], rerun)
        if rerun.get("trace_error"):
            differs = "; ".join(filter(None, [differs, f"trace not written: {rerun['trace_error']}"]))
        kept.append(KeptTrace(row["key"], row["point"], row["controller"], _why(row, metric, n_joints),
                              None if written is None else Path(written), differs))
    return kept


def traces_markdown(kept: list[KeptTrace], out_dir: Path) -> str:
    """The summary's section on the kept traces."""
    lines = ["", f"Traces of the {len(kept)} worst runs (failed first, then by the first kept metric), "
             "each re-run with its trace on:", ""]
    for trace in kept:
        where = f"`{trace.path.relative_to(out_dir)}`" if trace.path else "no trace (nothing to record)"
        check = "the re-run's metrics equal the table's" if trace.mismatch is None else \
            f"**the re-run differs from the table**: {trace.mismatch}"
        lines.append(f"- {where}: point {trace.point}, {trace.controller}, {trace.why}; {check}")
    return "\n".join(lines) + "\n"
