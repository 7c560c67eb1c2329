"""A study end to end: the study file and its base scenario read, every point resolved and checked,
the runs not yet in the journal sent to the engine, each result stored as it arrives, then the table
(results.parquet), the summary (summary.md) and, with matplotlib, the plots (plots/); with
keep_traces, the worst runs' traces (study.traces) before the summary, which lists them."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from core.scenario import ScenarioError, load_scenario
from sofntsm.study import journal
from sofntsm.study.engines import run_jobs
from sofntsm.study.job import Job
from sofntsm.study.points import resolve_points
from sofntsm.study.sampling import study_points
from sofntsm.study.study_file import StudyError, load_study
from sofntsm.study.table import build_table, failed, write_table

POINTS = "points"  # OUT/points/HASH.toml: each point's scenario file


@dataclass
class StudyOutcome:
    out_dir: Path
    runs: int  # rows of the table
    ran: int  # runs done by this call (the others were in the journal)
    failures: int  # safe stops and errors
    table_path: Path
    summary_path: Path | None
    plots: list[Path]
    traces: list = field(default_factory=list)  # study.traces.KeptTrace, worst first


def sweep(study_path: Path, engine: str = "local", workers: int = 1, address: str | None = None,
          out_dir: Path | None = None, resume: bool = False, progress: bool = True, keep_traces: int = 0
          ) -> StudyOutcome:
    study = load_study(study_path)
    if keep_traces:
        _check_rerun()
    try:
        base = load_scenario(study.scenario_path)
    except ScenarioError as error:
        if error.key or error.path != study.scenario_path:
            raise  # a bad base scenario: its own file and key
        raise StudyError(study.path, "study.scenario", f"{study.scenario_path}: {error.problem}") from None
    controllers = study.controllers or (base.controller,)
    out_dir = Path(out_dir or Path("runs") / "studies" / study.name)
    if journal.has_results(out_dir) and not resume:
        raise StudyError(study.path, "", f"{out_dir} holds results of a study already: --resume to go on, "
                                         "or another --out")
    points = resolve_points(study, study_points(study), base, out_dir / POINTS)

    jobs: dict[str, Job] = {}  # by key: points with equal values run once
    for resolved in points:
        for controller in controllers:
            key = resolved.key(controller)
            jobs.setdefault(key, Job(key, str(resolved.scenario_file), controller, study.metrics))
    results = journal.load(out_dir) if resume else {}
    todo = [job for key, job in jobs.items() if key not in results]

    from tqdm import tqdm

    with tqdm(total=len(todo), desc=study.name, unit="run", disable=None if progress else True, leave=False) as bar:
        for i, result in run_jobs(todo, engine, workers, address):
            journal.store(out_dir, todo[i], result)
            results[todo[i].key] = result
            bar.update()

    n_joints = base.model.n_joints
    table = build_table(study, points, controllers, results, n_joints, out_dir)
    table_path = write_table(table, out_dir)
    from sofntsm.study.summary import write_summary

    traces = []
    if keep_traces:
        from sofntsm.study.traces import keep_traces as keep

        traces = keep(table, jobs, results, study.metrics[0], n_joints, keep_traces, out_dir, workers)
    summary_path = write_summary(study, table, controllers, n_joints, out_dir, traces)
    plots = []
    try:
        from sofntsm.study.plots import write_plots
    except ImportError:  # matplotlib is the report extra
        pass
    else:
        plots = write_plots(study, table, controllers, n_joints, out_dir / "plots")
    return StudyOutcome(out_dir, table.num_rows, len(todo), sum(failed(table)), table_path, summary_path, plots,
                        traces)


def _check_rerun() -> None:
    """--keep-traces writes .rrd files: the rerun extra, asked for before anything runs."""
    from sofntsm.study.engines import EngineUnavailable

    try:
        import rerun  # noqa: F401
    except ImportError:
        raise EngineUnavailable("--keep-traces writes Rerun traces: pip install 'sofntsm-hil[rerun]'") from None
