"""`sofntsm tune STUDY.toml`: multi-objective gain tuning with Optuna (NSGA-II). The study file's axes
are the search space (uniform and log_uniform ranges only), its one controller the one tuned, its
metrics the objectives (each summed over the joints, minimized; a trial with repetitions takes the
mean over the seeds). Trials are asked in batches of `workers`, each a point resolved and checked
like a sweep's, run on the chosen engine; a run that fails fails its trial.

The trials live in Optuna's journal storage, OUT/optuna.journal (JournalStorage over a
JournalFileBackend, one line per change, appended): a tuning killed at any moment goes on with
--resume, keeping every trial it finished; a trial it had started is run again with the parameters
it had drawn (one stopped before it had drawn them all draws the rest, as it would have). Each trial's
parameters are drawn by a sampler seeded with the study's sampling.seed and the trial's number, so a resumed tuning draws what an uninterrupted one would have as long as
NSGA-II is in its first generation (random draws); after it, the draws follow the trials told so
far, as they do on another worker count. Writes trials.parquet, pareto.md and gains.toml
(study.tune_report)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from core.scenario import load_scenario
from sofntsm.study.engines import EngineUnavailable, engine_session, run_jobs
from sofntsm.study.job import Job
from sofntsm.study.points import resolve_points
from sofntsm.study.sampling import Point
from sofntsm.study.study_file import Study, StudyError, load_study
from sofntsm.study.table import write_table
from sofntsm.study.tune_report import choose, pareto_markdown, trial_rows, write_gains

TUNABLE = ("uniform", "log_uniform")
JOURNAL = "optuna.journal"
SEED_STRIDE = 1_000_003  # sampler seed of trial k: sampling.seed * SEED_STRIDE + k


@dataclass
class TuneOutcome:
    out_dir: Path
    trials: pa.Table
    pareto: list[int]  # trial numbers of the Pareto front
    chosen: int | None  # the trial whose gains gains.toml holds; None if no trial completed
    ran: int  # trials run by this call (the others were in the journal)


def _checked(study: Study) -> str:
    if len(study.controllers) != 1:
        raise StudyError(study.path, "study.controllers", "tune takes exactly one controller")
    if not study.axes:
        raise StudyError(study.path, "axes", "tune needs at least one axis to search")
    for i, axis in enumerate(study.axes):
        if axis.kind not in TUNABLE:
            raise StudyError(study.path, f"axes[{i}]", f"tune searches ranges: give {' or '.join(TUNABLE)}, not {axis.kind}")
    return study.controllers[0]


def _signature(study: Study) -> str:
    """What a journal must have been made with to be resumed by this study file."""
    return json.dumps({"axes": [[axis.key, axis.kind, list(axis.parameters)] for axis in study.axes],
                       "metrics": list(study.metrics), "controller": study.controllers[0],
                       "seeds": list(study.seeds), "sampling_seed": study.sampling_seed})


def _open_search(optuna, study: Study, out_dir: Path, resume: bool):
    journal = out_dir / JOURNAL
    if journal.exists() and not resume:
        raise StudyError(study.path, "", f"{out_dir} holds a tuning already: --resume to go on, or another --out")
    out_dir.mkdir(parents=True, exist_ok=True)
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    storage = JournalStorage(JournalFileBackend(str(journal)))
    search = optuna.create_study(storage=storage, study_name=study.name, load_if_exists=True,
                                 directions=["minimize"] * len(study.metrics))
    stored = search.user_attrs.get("study")
    if stored is None:
        search.set_user_attr("study", _signature(study))
    elif stored != _signature(study):
        raise StudyError(study.path, "", f"{journal} is of another search (axes, metrics, controller or seeds "
                                         "differ): give another --out")
    return storage, search


def tune(study_path: Path, trials: int, workers: int = 1, out_dir: Path | None = None, engine: str = "local",
         address: str | None = None, resume: bool = False, progress: bool = True) -> TuneOutcome:
    try:
        import optuna
    except ImportError:
        raise EngineUnavailable("tune needs Optuna: pip install 'sofntsm-hil[study-tune]'") from None
    study = load_study(study_path)
    controller = _checked(study)
    base = load_scenario(study.scenario_path)
    out_dir = Path(out_dir or Path("runs") / "tune" / study.name)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage, search = _open_search(optuna, study, out_dir, resume)
    study_id = storage.get_study_id_from_name(study.name)

    def fail(number: int, why: str) -> None:
        storage.set_trial_user_attr(storage.get_trial_id_from_study_id_trial_number(study_id, number), "error", why)
        search.tell(number, state=optuna.trial.TrialState.FAIL)

    def seed_sampler(number: int) -> None:
        search.sampler = optuna.samplers.NSGAIISampler(seed=study.sampling_seed * SEED_STRIDE + number)

    def ask() -> tuple[int, tuple]:
        seed_sampler(len(search.trials))  # the number the trial asked now gets
        trial = search.ask()
        return trial.number, _suggest(study, trial)

    def redrawn(interrupted) -> tuple[int, tuple]:
        """An interrupted trial's parameters: those it had drawn (a prefix of the axes), the rest drawn
        now by the sampler it was asked with, after it has drawn the prefix again unused, so that in
        NSGA-II's first generation the rest are what the uninterrupted trial would have drawn."""
        seed_sampler(interrupted.number)
        trial_id = storage.get_trial_id_from_study_id_trial_number(study_id, interrupted.number)
        trial = optuna.trial.Trial(search, trial_id)
        for axis in study.axes:
            if axis.key not in interrupted.params:
                break
            search.sampler.sample_independent(search, interrupted, axis.key, _distribution(optuna, axis))
        return interrupted.number, _suggest(study, trial)

    def batches():
        interrupted = [t for t in search.get_trials(deepcopy=False) if t.state == optuna.trial.TrialState.RUNNING]
        for k in range(0, len(interrupted), workers):
            yield [redrawn(t) for t in interrupted[k:k + workers]]
        while len(search.trials) < trials:
            yield [ask() for _ in range(min(workers, trials - len(search.trials)))]

    from tqdm import tqdm

    done = sum(t.state.is_finished() for t in search.get_trials(deepcopy=False))
    ran = 0
    with engine_session(engine, workers, address) as where, \
            tqdm(total=max(trials, done), initial=done, desc=f"tune {study.name}", unit="trial",
                 disable=None if progress else True, leave=False) as bar:
        for batch in batches():
            for number, objectives, why in _evaluate(study, controller, base, batch, out_dir, engine, workers, where):
                if why is None:
                    search.tell(number, objectives)
                else:
                    fail(number, why)
                ran += 1
                bar.update()
    frozen = search.get_trials(deepcopy=False)
    rows = trial_rows(study, frozen)
    table = pa.Table.from_pylist(rows)
    write_table(table, out_dir, "trials.parquet")
    pareto = sorted(trial.number for trial in search.best_trials)
    chosen = choose(study, rows, pareto)
    gains = write_gains(study, controller, base, rows, chosen, out_dir) if chosen is not None else None
    (out_dir / "pareto.md").write_text(pareto_markdown(study, rows, pareto, chosen, gains, out_dir))
    return TuneOutcome(out_dir, table, pareto, chosen, ran)


def _distribution(optuna, axis):
    """The distribution trial.suggest_float draws the axis from (_suggest)."""
    return optuna.distributions.FloatDistribution(*axis.parameters, log=axis.kind == "log_uniform")


def _suggest(study: Study, trial) -> tuple:
    return tuple((axis.key, trial.suggest_float(axis.key, *axis.parameters, log=axis.kind == "log_uniform"))
                 for axis in study.axes)


def _evaluate(study: Study, controller: str, base, batch: list[tuple[int, tuple]], out_dir: Path,
              engine: str, workers: int, address: str | None):
    """(trial number, objectives, None) per trial of the batch, or (number, None, why it failed)."""
    n_joints = base.model.n_joints
    points, owners = [], []
    for number, values in batch:
        mine = [Point(len(points) + k, values, seed) for k, seed in enumerate(study.seeds)]
        points += mine
        owners.append((number, mine))
    if not points:
        return
    resolved = resolve_points(study, points, base, out_dir / "points")
    jobs = [Job(p.key(controller), str(p.scenario_file), controller, study.metrics) for p in resolved]
    results = dict(run_jobs(jobs, engine, workers, address))
    for number, mine in owners:
        runs = [results[point.index] for point in mine]
        failed = next((run["error"] or run["safe_stop"] for run in runs if run["error"] or run["safe_stop"]), None)
        objectives = [float(np.mean([sum(run["metrics"].get(f"{name}_joint{j}", np.nan) for j in range(1, n_joints + 1))
                                     for run in runs])) for name in study.metrics]
        if failed or not all(np.isfinite(objectives)):
            yield number, None, failed or "a non-finite objective"
        else:
            yield number, objectives, None
