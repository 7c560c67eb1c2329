"""`sofntsm tune STUDY.toml`: multi-objective gain tuning with Optuna (NSGA-II, seeded by the study's
sampling.seed). The study file's axes are the search space (uniform and log_uniform ranges only), its
one controller the one tuned, its metrics the objectives (each summed over the joints, minimized; a
trial with repetitions takes the mean over the seeds). Trials are asked in batches of `workers`,
each a point resolved and checked like a sweep's, run on the local pool; a run that fails fails its
trial. Writes trials.parquet (trial, parameters, objectives, state) and pareto.md (the trials no
other dominates)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from core.scenario import load_scenario
from sofntsm.study.engines import run_jobs
from sofntsm.study.job import Job
from sofntsm.study.points import resolve_points
from sofntsm.study.sampling import Point
from sofntsm.study.study_file import Study, StudyError, load_study
from sofntsm.study.table import write_table

TUNABLE = ("uniform", "log_uniform")


@dataclass
class TuneOutcome:
    out_dir: Path
    trials: pa.Table
    pareto: list[int]  # trial numbers of the Pareto front


def _checked(study: Study) -> str:
    if len(study.controllers) != 1:
        raise StudyError(study.path, "study.controllers", "tune takes exactly one controller")
    if not study.axes:
        raise StudyError(study.path, "axes", "tune needs at least one axis to search")
    for i, axis in enumerate(study.axes):
        if axis.kind not in TUNABLE:
            raise StudyError(study.path, f"axes[{i}]", f"tune searches ranges: give {' or '.join(TUNABLE)}, not {axis.kind}")
    return study.controllers[0]


def tune(study_path: Path, trials: int, workers: int = 1, out_dir: Path | None = None) -> TuneOutcome:
    try:
        import optuna
    except ImportError:
        from sofntsm.study.engines import EngineUnavailable

        raise EngineUnavailable("tune needs Optuna: pip install 'sofntsm-hil[study-tune]'") from None
    study = load_study(study_path)
    controller = _checked(study)
    base = load_scenario(study.scenario_path)
    n_joints = base.model.n_joints
    out_dir = Path(out_dir or Path("runs") / "tune" / study.name)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    search = optuna.create_study(directions=["minimize"] * len(study.metrics),
                                 sampler=optuna.samplers.NSGAIISampler(seed=study.sampling_seed))
    rows: list[dict] = []
    while len(rows) < trials:
        batch = [search.ask() for _ in range(min(workers, trials - len(rows)))]
        points, per_trial = [], []
        for trial in batch:
            values = tuple((axis.key, trial.suggest_float(axis.key, *axis.parameters, log=axis.kind == "log_uniform"))
                           for axis in study.axes)
            mine = [Point(len(points) + k, values, seed) for k, seed in enumerate(study.seeds)]
            points += mine
            per_trial.append((trial, values, mine))
        resolved = resolve_points(study, points, base, out_dir / "points")
        jobs = [Job(p.key(controller), str(p.scenario_file), controller, study.metrics) for p in resolved]
        results = dict(run_jobs(jobs, "local", workers))
        for trial, values, mine in per_trial:
            runs = [results[point.index] for point in mine]
            row = {"trial": trial.number, **dict(values), "state": "complete", "error": None}
            failed = next((run["error"] or run["safe_stop"] for run in runs if run["error"] or run["safe_stop"]), None)
            objectives = [float(np.mean([sum(run["metrics"].get(f"{name}_joint{j}", np.nan) for j in range(1, n_joints + 1))
                                         for run in runs])) for name in study.metrics]
            if failed or not all(np.isfinite(objectives)):
                search.tell(trial, state=optuna.trial.TrialState.FAIL)
                row.update(state="failed", error=failed or "a non-finite objective")
                objectives = [np.nan] * len(objectives)
            else:
                search.tell(trial, objectives)
            row.update({name: value for name, value in zip(study.metrics, objectives)})
            rows.append(row)
    table = pa.Table.from_pylist(rows)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_table(table, out_dir, "trials.parquet")
    pareto = sorted(trial.number for trial in search.best_trials)
    (out_dir / "pareto.md").write_text(_pareto_markdown(study, rows, pareto))
    return TuneOutcome(out_dir, table, pareto)


def _pareto_markdown(study: Study, rows: list[dict], pareto: list[int]) -> str:
    header = ["trial", *(axis.key for axis in study.axes), *(f"{name} (sum over joints)" for name in study.metrics)]
    lines = [f"# Tuning {study.name}: the Pareto front ({len(pareto)} of {len(rows)} trials)", "",
             "| " + " | ".join(header) + " |", "|" + "---:|" * len(header)]
    for row in rows:
        if row["trial"] in pareto:
            cells = [str(row["trial"]), *(f"{row[axis.key]:.5g}" for axis in study.axes),
                     *(f"{row[name]:.5g}" for name in study.metrics)]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
